"""What a run returns: the archive, the metrics and the final population."""

from __future__ import annotations

import copy
import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.lineage.store import LineageStore
from qdmod.representation import Representation
from qdmod.run.files import archive_frame, nullable_parents
from qdmod.run.manifest import save_files

if TYPE_CHECKING:
    import pandas as pd  # imported on first use: import qdmod stays cheap

if TYPE_CHECKING:  # pyribs is imported on first use, not with qdmod
    from ribs.archives import GridArchive

#: File name of a run's configuration inside its run directory.
CONFIG_NAME = "config.json"
#: The metrics table of a saved result (written when a run ends, not as it starts).
METRICS_NAME = "metrics.csv"
#: File name of a run's lineage store inside its run directory (as ``LINEAGE_NAME`` of
#: :mod:`qdmod.lineage.recorder`).
LINEAGE_FILE = "lineage.sqlite"


@dataclass
class Result:
    """The outcome of :meth:`qdmod.Optimizer.run`.

    Attributes
    ----------
    archive : ribs.archives.GridArchive
        Elites over the task's descriptor grid (for population-based strategies: the
        final population projected into it, what the metrics measure; the same as
        :attr:`population_archive`), as they were when the result was made: a copy
        (see :func:`copy_archive`), which a run that goes on leaves unchanged.
    metrics : pandas.DataFrame
        One row per batch; see :data:`qdmod.metrics.METRIC_COLUMNS`.
    population : pandas.DataFrame
        The final population (the archive's elites for MAP-Elites), one row per
        individual: id, parents, operator, birth, fitness, descriptors, genome and any
        strategy-specific columns (e.g. curiosity).
    config : dict
        Everything needed to repeat the run (strategy, parameters, task, seed, ...).
    lineage : LineageStore or None
        Every individual of the run and its membership events (None with lineage off).
    representation : Representation or None
        The task's representation, used to write non-array genomes as text.
    all_time_archive : ribs.archives.GridArchive or None
        The best of every individual evaluated in the run, per cell: for MAP-Elites
        :attr:`archive` itself, for the GA and NSGA-II an archive fed every evaluated
        batch (so, unlike :attr:`archive`, it never loses a cell). A copy.
    descriptor_names : tuple of str
        The task's descriptor names (:attr:`qdmod.DescriptorSpace.names`), which name
        the descriptor columns of ``archive.csv`` as they name those of the population,
        the lineage's tables and SQL. Empty: the lineage's names, else ``measure_0`` ...
    """

    archive: GridArchive
    metrics: pd.DataFrame
    population: pd.DataFrame
    config: dict[str, Any] = field(default_factory=dict)
    lineage: LineageStore | None = None
    representation: Representation | None = None
    all_time_archive: GridArchive | None = None
    descriptor_names: tuple[str, ...] = ()

    @property
    def population_archive(self) -> GridArchive:
        """The final population on the grid: :attr:`archive` (for MAP-Elites, its elites).

        Named apart from :attr:`all_time_archive`, the best of every evaluation.
        """
        return self.archive

    def __repr__(self) -> str:
        """One short line: strategy, task, evaluations, best fitness and coverage.

        Not the dataclass's, which printed every field: the archive, the metrics and the
        population, hundreds of lines.
        """
        task = self.config.get("task")
        name = task.get("name") if isinstance(task, dict) else task
        evaluations, best, coverage = 0, math.nan, math.nan
        if len(self.metrics):
            last = self.metrics.iloc[-1]
            evaluations = int(last.get("evaluations", 0))
            best = float(last.get("best_fitness", math.nan))
            coverage = float(last.get("coverage", math.nan))
        return (f"Result(strategy={self.config.get('strategy')!r}, task={name!r}, "
                f"evaluations={evaluations}, best_fitness={best:.6g}, "
                f"coverage={coverage:.4g})")

    def save(self, directory: str | Path) -> Path:
        """Writes ``archive.csv``, ``population.csv``, ``metrics.csv`` and ``config.json``.

        ``archive.csv`` and ``population.csv`` are sorted best first (by objective and
        fitness; failed rows last). Both name each descriptor column by the task's
        descriptor name (:attr:`descriptor_names`; ``archive.csv`` does not keep pyribs'
        ``measures_0`` ...), and both have ``parent_0`` and ``parent_1``, an empty cell
        where there is no parent (``qdmod.run.files.read_run_table`` reads them back,
        and the ``-1`` of earlier versions, as <NA>). ``archive.csv`` holds an object
        genome (a robot morphology) as its representation's text form (the morphology
        JSON), real-vector genomes as columns ``solution_0``, ...

        Real-vector genomes are also written as ``population_genomes.npy`` (row ``i`` is
        the genome of population row ``i``), other genomes as ``population_genomes.jsonl``
        (line ``i``: the representation's text form); ``population.csv`` leaves the
        genome out.
        The lineage store is copied to ``lineage.sqlite`` unless it is already there.
        ``manifest.json`` records the SHA-256 and size of every file written (and that
        the lineage store is there, which checksums its own batches; see
        :mod:`qdmod.run.manifest`), so ``qdmod analyse``, ``replay`` and ``resume`` notice a
        file changed afterwards.

        Each file is written to a temporary file beside it and renamed over it, so a
        full disk or a read-only directory leaves every file either as it was or
        complete; the ``OSError`` then names the file that could not be written.
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        writers: dict[str, Callable[[Path], Any]] = {}
        if self.lineage is not None:
            target = out / LINEAGE_FILE
            if not target.exists() or not target.samefile(self.lineage.path):
                writers[LINEAGE_FILE] = self.lineage.copy_to
        names = self.descriptor_names or (
            tuple(self.lineage.descriptor_names) if self.lineage is not None else ())
        archive = _by_fitness(archive_frame(self.archive, names), "objective")
        if "solution" in archive.columns and self.representation is not None:
            # object genomes (robot morphologies) as their JSON, not their Python repr
            archive["solution"] = [self.representation.serialize(g).replace("\n", " ")
                                   for g in archive["solution"]]
        writers["archive.csv"] = lambda p: archive.to_csv(p, index=False)
        writers[METRICS_NAME] = lambda p: self.metrics.to_csv(p, index=False)
        ordered = _by_fitness(self.population, "fitness")  # genomes row for row with it
        population = nullable_parents(ordered.drop(columns=["genome"], errors="ignore"))
        writers["population.csv"] = lambda p: population.to_csv(p, index=False)
        if "genome" in ordered and len(ordered):
            genomes = ordered["genome"].to_list()
            if isinstance(genomes[0], np.ndarray) and genomes[0].dtype != object:
                stacked = np.stack(genomes)

                def write_npy(path: Path) -> None:
                    with open(path, "wb") as f:
                        np.save(f, stacked)

                writers["population_genomes.npy"] = write_npy
            elif self.representation is not None:
                lines = [self.representation.serialize(g).replace("\n", " ") for g in genomes]
                writers["population_genomes.jsonl"] = \
                    lambda p: p.write_text("\n".join(lines) + "\n")
        writers[CONFIG_NAME] = functools.partial(write_config, config=self.config)
        save_files(out, writers, own_checksums=[LINEAGE_FILE] if self.lineage else [])
        return out


def _by_fitness(frame: pd.DataFrame, column: str) -> pd.DataFrame:
    """``frame`` best first by ``column`` (ties and NaN in their order, NaN last)."""
    if column not in frame or not len(frame):
        return frame
    return frame.sort_values(column, ascending=False, kind="stable",
                             na_position="last").reset_index(drop=True)


def write_config(path: Path, config: dict[str, Any]) -> None:
    """Writes a run's ``config`` to ``path`` as indented JSON (NumPy values as numbers).

    Parameters
    ----------
    path : Path
        The file to write.
    config : dict
        JSON-serialisable but for NumPy scalars and arrays.
    """
    with open(path, "w") as f:
        json.dump(config, f, indent=2, default=_json_default)
        f.write("\n")


def copy_archive(archive: GridArchive) -> GridArchive:
    """An independent copy of ``archive``: adding to either leaves the other unchanged.

    Everything is deep-copied (elite data, statistics, the sampling generator) except
    the genome objects of an object-dtype archive, which the copy shares: genomes are
    never modified in place (a representation's operators return new ones), and
    deep-copying 10 000 robot genomes takes seconds where this takes tens of
    milliseconds.

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        Any pyribs archive.

    Returns
    -------
    ribs.archives.GridArchive
        A new archive of the same class, elites and statistics.
    """
    solutions = archive.data("solution")
    shared = {id(g): g for g in solutions} if solutions.dtype == object else {}
    return copy.deepcopy(archive, shared)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
