"""What a run returns: the archive, the metrics and the final population."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from ribs.archives import GridArchive

from qdmod.lineage.store import LineageStore
from qdmod.representation import Representation


@dataclass
class Result:
    """The outcome of :meth:`qdmod.Optimizer.run`.

    Attributes
    ----------
    archive : ribs.archives.GridArchive
        Elites over the task's descriptor grid (for population-based strategies: the
        final population projected into it).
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
    """

    archive: GridArchive
    metrics: pd.DataFrame
    population: pd.DataFrame
    config: dict[str, Any] = field(default_factory=dict)
    lineage: LineageStore | None = None
    representation: Representation | None = None

    def save(self, directory: str | Path) -> Path:
        """Writes ``archive.csv``, ``population.csv``, ``metrics.csv`` and ``config.json``.

        Real-vector genomes are also written as ``population_genomes.npy`` (row ``i`` is
        the genome of population row ``i``), other genomes as ``population_genomes.jsonl``
        (line ``i``: the representation's text form); ``population.csv`` leaves the
        genome out.
        The lineage store is copied to ``lineage.sqlite`` unless it is already there.
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        if self.lineage is not None:
            target = out / "lineage.sqlite"
            if not target.exists() or not target.samefile(self.lineage.path):
                self.lineage.copy_to(target)
        self.archive.data(return_type="pandas").to_csv(out / "archive.csv", index=False)
        self.metrics.to_csv(out / "metrics.csv", index=False)
        population = self.population.drop(columns=["genome"], errors="ignore")
        population.to_csv(out / "population.csv", index=False)
        if "genome" in self.population and len(self.population):
            genomes = self.population["genome"].to_list()
            if isinstance(genomes[0], np.ndarray) and genomes[0].dtype != object:
                np.save(out / "population_genomes.npy", np.stack(genomes))
            elif self.representation is not None:
                lines = [self.representation.serialize(g).replace("\n", " ") for g in genomes]
                (out / "population_genomes.jsonl").write_text("\n".join(lines) + "\n")
        with open(out / "config.json", "w") as f:
            json.dump(self.config, f, indent=2, default=_json_default)
            f.write("\n")
        return out


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
