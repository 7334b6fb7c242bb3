"""The paper's experiments (``qdmod bench paper``).

The study of stepping stones in quality-diversity for modular robots, with its scales,
ablations, report and figures.

:mod:`~qdmod.paper.scales` (smoke, small, medium and paper sizes, with the paper's
ratios), :mod:`~qdmod.paper.task_params` (the paper's robot-task parameters per
strategy, also applied by ``qdmod run``), :mod:`~qdmod.paper.plan` (the runs of a
scale: experiments, strategies, terrains, repetitions, seeds),
:mod:`~qdmod.paper.runner` (runs them, resumably, locally or on Dask),
:mod:`~qdmod.paper.report` with :mod:`~qdmod.paper.findings` and
:mod:`~qdmod.paper.figures` (the paper's statistics and figures),
:mod:`~qdmod.paper.ablations` with :mod:`~qdmod.paper.ablation_report` (the original
framework's defects, switchable) and :mod:`~qdmod.paper.cli` (the command line).
The performance suite (``qdmod bench perf``) is not part of the package: it lives in
``benchmarks/`` of the source checkout.

``qdmod.paper.paper_task(strategy, task="locomotion", **params)`` makes the robot task
(or its surrogate) with the paper's parameters for a strategy.
"""

from qdmod.paper.task_params import PAPER_TASK_PARAMS, paper_task, paper_task_params

__all__ = ["PAPER_TASK_PARAMS", "paper_task", "paper_task_params"]
