"""Did a transfer run's robots meet the new terrain? Their first scores against the flat ones.

A transfer run's first batch is its source's final population, re-scored on the new
terrain. A robot that never reaches the terrain's feature in the simulated time scores
exactly what it scored on flat ground; a transfer in which every robot does so measured
nothing about the terrain, and the report says so instead of stating a finding.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from qdmod.lineage.store import LineageStore
from qdmod.task import Task

#: A robot met the terrain when its first score on it differs from its flat one by more
#: than this fraction of the flat score...
RELATIVE_CHANGE = 0.01
#: ...and by more than this (m).
ABSOLUTE_CHANGE = 0.002


@dataclass(frozen=True)
class TerrainContact:
    """How many of a transfer run's first robots scored differently than on flat ground.

    Attributes
    ----------
    robots : int
        Robots of the first batch that are in the source's final population.
    changed : int
        Of them, those whose fitness changed by more than :data:`RELATIVE_CHANGE` and
        :data:`ABSOLUTE_CHANGE`.
    """

    robots: int
    changed: int

    @property
    def share(self) -> float:
        """``changed / robots`` (NaN without robots)."""
        return self.changed / self.robots if self.robots else float("nan")


def _source_fitness(source: Path, task: Task) -> dict[str, float]:
    """Canonical genome text -> recorded fitness, for the source's final population."""
    lines = [line for line in (source / "population_genomes.jsonl").read_text().splitlines()
             if line.strip()]
    fitness = pd.read_csv(source / "population.csv")["fitness"].to_numpy(float)
    rep = task.representation
    return {rep.serialize(rep.deserialize(text)): float(f)
            for text, f in zip(lines, fitness, strict=True)}


def terrain_contact(transfer: str | Path, source: str | Path, task: Task) -> TerrainContact:
    """Compares a transfer run's first batch with its source's flat scores, robot by robot.

    Parameters
    ----------
    transfer, source : str or Path
        The finished transfer run's folder (with its lineage) and its source run's
        (with its saved population and genomes).
    task : Task
        The runs' task (for the genome representation).
    """
    flat = _source_fitness(Path(source), task)
    store = LineageStore(Path(transfer) / "lineage.sqlite", readonly=True)
    try:
        first = store.individuals().query("batch == 0")
        texts = [store.individual(int(i), genomes=True)["genome"] for i in first["id"]]
    finally:
        store.close()
    rep = task.representation
    robots = changed = 0
    for text, fitness in zip(texts, first["fitness"].to_numpy(float), strict=True):
        before = flat.get(rep.serialize(rep.deserialize(text)))
        if before is None:
            continue
        robots += 1
        change = abs(fitness - before)
        changed += bool(change > ABSOLUTE_CHANGE and change > RELATIVE_CHANGE * abs(before))
    return TerrainContact(robots, changed)


__all__ = ["ABSOLUTE_CHANGE", "RELATIVE_CHANGE", "TerrainContact", "terrain_contact"]
