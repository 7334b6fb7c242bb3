"""The callback that writes every batch and its membership changes to a LineageStore."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.callbacks import Callback
from qdmod.individuals import Individuals
from qdmod.lineage.store import LineageStore

if TYPE_CHECKING:
    from qdmod.optimizer import Optimizer


class LineageRecorder(Callback):
    """Records a run in a :class:`LineageStore`, one transaction per batch.

    Membership changes come from the strategy's
    :meth:`~qdmod.strategies.Strategy.membership_changes` when it knows them, else from
    comparing the population's ids before and after each batch.

    Parameters
    ----------
    path : str or Path
        The SQLite file to create (it must not hold another run).
    genomes : bool, optional
        Store every genome (serialised by the task's representation). None: the
        representation's default (on for robots, off for cheap real-vector tasks).
    """

    def __init__(self, path: str | Path, genomes: bool | None = None) -> None:
        self.path = Path(path)
        self.genomes = genomes
        self.store: LineageStore | None = None
        self._previous_ids = np.empty(0, dtype=np.int64)

    def state(self) -> dict[str, Any]:
        """What a checkpoint needs to continue recording (see :meth:`resume`)."""
        return {"path": str(self.path), "genomes": self.genomes,
                "previous_ids": self._previous_ids}

    @classmethod
    def resume(cls, state: dict[str, Any], batches: int) -> LineageRecorder:
        """Reopens a recorder from :meth:`state`, dropping batches recorded after
        ``batches`` (those a crash left beyond the checkpoint)."""
        recorder = cls(state["path"], genomes=state["genomes"])
        recorder._previous_ids = np.asarray(state["previous_ids"], dtype=np.int64)
        if recorder.path.exists():
            recorder.store = LineageStore(recorder.path)
            recorder.store.truncate(batches)
        return recorder

    def _open(self, optimizer: Optimizer) -> LineageStore:
        if self.path.exists() and self.path.stat().st_size > 0:
            raise FileExistsError(f"lineage store {self.path} already exists; "
                                  "choose another run directory or lineage path")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        store = LineageStore(self.path, list(optimizer.task.descriptor_space.names))
        store.set_meta(
            strategy=optimizer.strategy.name,
            membership=optimizer.strategy.membership,
            config=optimizer.config,
        )
        if self.genomes is None:
            self.genomes = bool(optimizer.task.representation.store_genomes)
        return store

    def on_batch(self, optimizer: Optimizer, batch: Individuals, metrics: dict[str, Any]) -> None:
        """Writes the batch, its genomes if enabled, and who entered and left."""
        if self.store is None:
            self.store = self._open(optimizer)
        strategy = optimizer.strategy
        changes = strategy.membership_changes()
        if changes is None:
            current = np.sort(strategy.population().ids)
            entered = np.setdiff1d(current, self._previous_ids, assume_unique=True)
            left = np.setdiff1d(self._previous_ids, current, assume_unique=True)
            self._previous_ids = current
        else:
            entered, left = changes
        genomes = None
        if self.genomes:
            serialise = optimizer.task.representation.serialize
            genomes = [serialise(g) for g in batch.genomes]
        self.store.write_batch(
            batch,
            batch_index=int(metrics["batch"]),
            evaluation=int(metrics["evaluations"]),
            entered=np.asarray(entered, dtype=np.int64),
            left=np.asarray(left, dtype=np.int64),
            membership=strategy.membership,
            genomes=genomes,
        )

    def close(self) -> None:
        """Closes the store."""
        if self.store is not None:
            self.store.close()
