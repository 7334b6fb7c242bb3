"""qdmod's performance suite: one module per benchmark.

The benchmarks run together as ``qdmod bench perf`` (one table) or one at a time as
``python -m benchmarks.NAME`` (its own, longer report).

Each module measures and returns plain rows and has a ``main()`` command line:
:mod:`~benchmarks.robot_eval` (robot evaluation cost per size and terrain),
:mod:`~benchmarks.physics_study` (the study behind the physics settings),
:mod:`~benchmarks.sphere_overhead` (qdmod against a raw pyribs loop),
:mod:`~benchmarks.lineage_overhead`, :mod:`~benchmarks.rerun_overhead`,
:mod:`~benchmarks.parallel` and :mod:`~benchmarks.ancestry`; :mod:`~benchmarks.parts`
names them and their sizes and :mod:`~benchmarks.suite` runs them and prints one table.
The studies :mod:`~benchmarks.solver_options`, :mod:`~benchmarks.convergence_ladder`,
:mod:`~benchmarks.short_run_converged` and :mod:`~benchmarks.surrogate` are command lines
only. ``results/`` holds committed outputs with the commands that made them.

This folder belongs to the source checkout, not to the installed ``qdmod`` package.
"""
