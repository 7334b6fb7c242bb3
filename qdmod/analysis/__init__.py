"""Analysis of finished runs: stepping-stone (ancestry) metrics, statistics, figures."""

from qdmod.analysis.ancestry import (
    Genealogy,
    ancestry_over_time,
    cell_index,
    population_ancestry,
)
from qdmod.analysis.report import analyse
from qdmod.analysis.runs import (
    AncestryGraph,
    Run,
    ancestry_graph,
    ancestry_table,
    archive_table,
    descriptor_space,
    final_table,
    load_run,
    load_runs,
    metrics_table,
)
from qdmod.analysis.statistics import (
    FitnessModel,
    MeanCI,
    fit_fitness_model,
    mean_ci,
    pairwise_mannwhitney,
)

__all__ = [
    "AncestryGraph",
    "FitnessModel",
    "Genealogy",
    "MeanCI",
    "Run",
    "analyse",
    "ancestry_graph",
    "ancestry_over_time",
    "ancestry_table",
    "archive_table",
    "cell_index",
    "descriptor_space",
    "final_table",
    "fit_fitness_model",
    "load_run",
    "load_runs",
    "mean_ci",
    "metrics_table",
    "pairwise_mannwhitney",
    "population_ancestry",
]
