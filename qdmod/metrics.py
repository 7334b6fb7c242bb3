"""QD metrics of an archive, as recorded after every batch."""

from __future__ import annotations

from typing import TYPE_CHECKING

from qdmod.descriptor_space import DescriptorSpace

#: Columns of ``Result.metrics``, in order.
METRIC_COLUMNS = (
    "batch",
    "evaluations",
    "best_fitness",
    "mean_fitness",
    "coverage",
    "coverage_reachable",
    "qd_score",
    "num_elites",
    "batch_size",
    "batch_failed",
    "batch_best_fitness",
    "elapsed_s",
)

if TYPE_CHECKING:  # pyribs is imported on first use, not with qdmod
    from ribs.archives import GridArchive


def archive_metrics(archive: GridArchive, space: DescriptorSpace) -> dict[str, float | int]:
    """Best and mean fitness, coverage, QD-score and number of elites of ``archive``.

    ``coverage`` is the fraction of all cells holding an elite; ``coverage_reachable``
    the fraction of the cells the task declares reachable (equal to ``coverage`` when it
    declares none). ``qd_score`` is pyribs' QD-score with the task's offset: the sum over
    elites of ``fitness - offset``. Best and mean fitness are NaN for an empty archive.
    """
    stats = archive.stats
    num = int(stats.num_elites)
    if space.reachable is None:
        reachable = num
    else:
        occupied = archive.data("index")
        reachable = int(space.reachable.reshape(-1)[occupied].sum())
    return {
        "best_fitness": float("nan") if stats.obj_max is None else float(stats.obj_max),
        "mean_fitness": float("nan") if stats.obj_mean is None else float(stats.obj_mean),
        "coverage": float(stats.coverage),
        "coverage_reachable": reachable / space.reachable_cells,
        "qd_score": float(stats.qd_score),
        "num_elites": num,
    }
