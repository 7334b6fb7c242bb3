"""Analysis of finished runs: stepping-stone (ancestry) metrics, statistics, figures."""

from qdmod.analysis.ancestry import (
    Genealogy,
    ancestry_over_time,
    cell_index,
    population_ancestry,
)

__all__ = ["Genealogy", "ancestry_over_time", "cell_index", "population_ancestry"]
