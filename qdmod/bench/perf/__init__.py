"""The performance suite, ``qdmod bench perf``.

One module per benchmark, each measuring and returning plain rows (no printing):
:mod:`~qdmod.bench.perf.robot_eval` (robot evaluation cost per size and terrain, with
:mod:`~qdmod.bench.perf.solver_study`), :mod:`~qdmod.bench.perf.sphere_overhead`
(qdmod against a raw pyribs loop), :mod:`~qdmod.bench.perf.lineage_overhead`,
:mod:`~qdmod.bench.perf.rerun_overhead`, :mod:`~qdmod.bench.perf.parallel` and
:mod:`~qdmod.bench.perf.ancestry`. :mod:`~qdmod.bench.perf.parts` names them and their
sizes, :mod:`~qdmod.bench.perf.command` runs them and prints one table. The scripts in
``benchmarks/`` are command lines over the same functions.
"""

from qdmod.bench.perf.command import add_perf_arguments, run_perf

__all__ = ["add_perf_arguments", "run_perf"]
