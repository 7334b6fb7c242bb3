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
    FITNESS_MODELS,
    PAPER_MODEL,
    FitnessModel,
    MeanCI,
    ModelSpec,
    fit_fitness_model,
    fit_fitness_models,
    mean_ci,
    pairwise_mannwhitney,
)

__all__ = [
    "FITNESS_MODELS",
    "PAPER_MODEL",
    "AncestryGraph",
    "FitnessModel",
    "Genealogy",
    "MeanCI",
    "ModelSpec",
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
    "fit_fitness_models",
    "load_run",
    "load_runs",
    "mean_ci",
    "metrics_table",
    "pairwise_mannwhitney",
    "population_ancestry",
]
