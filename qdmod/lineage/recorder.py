"""The callback that writes every batch and its membership changes to a LineageStore."""

from __future__ import annotations

import os
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.callbacks import Callback
from qdmod.errors import LineageError, LineageExistsError
from qdmod.individuals import Individuals
from qdmod.lineage.store import LineageStore

if TYPE_CHECKING:
    from qdmod.optimizer import Optimizer

#: File name of a run's lineage store inside its run directory.
LINEAGE_NAME = "lineage.sqlite"


class LineageRecorder(Callback):
    """Records a run in a :class:`LineageStore`, one transaction per batch.

    Membership changes come from the strategy's
    :meth:`~qdmod.strategies.Strategy.membership_changes` when it knows them, else from
    comparing the population's ids before and after each batch.

    The :class:`~qdmod.Optimizer` makes one from its ``lineage=`` argument; its
    :attr:`order` calls it first among the callbacks, so that a checkpoint taken after a batch (by a
    :class:`~qdmod.Checkpointer` later in the list) counts that batch as recorded.

    Parameters
    ----------
    path : str or Path, optional
        The SQLite file to create (it must not hold another run). None: the run
        directory's ``lineage.sqlite`` if the Optimizer has one, else a file in a new
        temporary directory, removed when the Optimizer is closed (or the store is
        garbage-collected).
    genomes : bool, optional
        Store every genome (serialised by the task's representation). None: the
        representation's default (on for robots, off for cheap real-vector tasks).
    """

    #: The key of this callback's state in a checkpoint's ``callbacks``.
    state_key = "lineage"
    order = 0

    def __init__(self, path: str | Path | None = None, genomes: bool | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.genomes = genomes
        self.store: LineageStore | None = None
        self._previous_ids = np.empty(0, dtype=np.int64)
        self._checksum: str | None = None  # that of the last batch recorded
        self._temporary: Path | None = None  # a directory this recorder made and removes

    def state(self, run_dir: Path | None = None) -> dict[str, Any]:
        """What a checkpoint needs to continue recording (see :meth:`from_state`).

        The path is stored relative to ``run_dir`` when the store is inside it, so a
        run folder that is moved or copied records into its own store when resumed.
        ``checksum`` is that of the last batch recorded (the head of the store's chain
        of batch checksums), by which resume knows the store is the one this state
        describes.
        """
        if self.store is not None:  # every batch told so far is in the file
            self.store.flush()
            batches = self.store.batches
            self._checksum = self.store.batch_checksum(batches - 1) if batches else None
        path = self.path
        if path is not None and run_dir is not None:
            try:
                path = path.resolve().relative_to(Path(run_dir).resolve())
            except ValueError:
                pass
        return {"path": None if path is None else str(path), "genomes": self.genomes,
                "previous_ids": self._previous_ids, "checksum": self._checksum}

    @classmethod
    def from_state(cls, state: dict[str, Any], batches: int,
                   run_dir: Path | None = None) -> LineageRecorder:
        """Reopens a recorder from :meth:`state`, dropping batches recorded after ``batches``.

        Those are the batches a crash left beyond the checkpoint. A relative path is
        taken relative to ``run_dir``.

        The store must hold the ``batches`` batches the checkpoint counted, intact (their
        checksums are checked) and ending in the batch the checkpoint recorded.

        Raises
        ------
        ValueError
            If ``state`` lacks an entry or has one of the wrong type.
        qdmod.lineage.LineageError
            If the store is missing or empty although the checkpoint counts batches in
            it, holds fewer batches (it was deleted or replaced after the checkpoint),
            holds a batch that does not match its checksum, or holds another run's
            batches; or if it cannot be opened or written (a full disk). The message
            names the file (and the batch).
        """
        cls.check_state(state)
        path = Path(state["path"])
        if not path.is_absolute() and run_dir is not None:
            path = Path(run_dir) / path
        recorder = cls(path, genomes=state["genomes"])
        recorder._previous_ids = np.asarray(state["previous_ids"], dtype=np.int64)
        recorder._checksum = state.get("checksum")
        if recorder.path is None:
            return recorder
        present = recorder.path.is_file() and recorder.path.stat().st_size > 0
        if not present:
            if batches:
                what = "empty" if recorder.path.exists() else "missing"
                raise LineageError(
                    f"lineage store {recorder.path} is {what}, but the checkpoint counts "
                    f"{batches} batches in it: it was deleted or replaced after the run wrote "
                    "it; restore it from a copy, or re-run the run")
            return recorder
        # Checked read-only first: a store that is refused is left as it was, byte for byte.
        with LineageStore(recorder.path, readonly=True) as probe:
            recorder._check_store(probe, batches, state.get("checksum"))
        store = LineageStore(recorder.path)
        try:
            store.truncate(batches)
        except BaseException:
            store.close()
            raise
        recorder.store = store
        if recorder._checksum is None and batches:  # a checkpoint from before checksums
            recorder._checksum = store.batch_checksum(batches - 1)
        return recorder

    @staticmethod
    def _check_store(store: LineageStore, batches: int, checksum: str | None) -> None:
        """Raises LineageError unless ``store`` holds the checkpoint's ``batches`` batches.

        They must be intact and end in the batch whose checksum the checkpoint recorded
        (``checksum``; None: not recorded).
        """
        held = store.batches
        if held < batches:
            raise LineageError(
                f"lineage store {store.path} holds {held} batches, but the checkpoint counts "
                f"{batches}: it was deleted, replaced or truncated after the run wrote it; "
                "restore it from a copy, or re-run the run")
        store.verify(batches)
        if checksum is not None and batches and not store.knows_checksum(batches - 1, checksum):
            raise LineageError(
                f"lineage store {store.path} is not the one the checkpoint was written with "
                f"(its batch {batches - 1} differs): it was replaced after the run wrote it; "
                "restore it from a copy, or re-run the run")

    @staticmethod
    def check_state(state: dict[str, Any]) -> None:
        """Raises ``ValueError`` naming what a :meth:`state` dict lacks or has wrong."""
        missing = {"path", "genomes", "previous_ids"} - set(state)
        if missing:
            raise ValueError(f"its 'lineage' lacks {sorted(missing)}")
        if not isinstance(state["path"], str | os.PathLike):
            raise ValueError(f"its lineage path must be a path, got {state['path']!r}")
        if state["genomes"] is not None and not isinstance(state["genomes"], bool):
            raise ValueError(f"its lineage 'genomes' must be a bool or None, "
                             f"got {state['genomes']!r}")
        checksum = state.get("checksum")
        if checksum is not None and not isinstance(checksum, str):
            raise ValueError(f"its lineage 'checksum' must be a str or None, got {checksum!r}")

    def target(self, optimizer: Optimizer) -> Path | None:
        """The store this recorder writes to for ``optimizer`` (None: a temporary one)."""
        if self.path is not None:
            return self.path
        return None if optimizer.run_dir is None else optimizer.run_dir / LINEAGE_NAME

    def on_start(self, optimizer: Optimizer) -> None:
        """Creates the store, its tables and its ``meta``, before the first evaluation.

        So that a reader of a running run (``sqlite3 lineage.sqlite``) finds the schema
        from the start, not a missing file (which ``sqlite3`` would create, empty). A
        resumed recorder has its store open already.

        Raises
        ------
        FileExistsError
            If the store's path holds a lineage store (of another run) and this recorder
            has not opened it (a resumed recorder has).
        qdmod.lineage.LineageError
            If the store cannot be created.
        ValueError
            If the task's descriptor names cannot name its columns
            (:func:`qdmod.lineage.schema.check_descriptor_names`).
        """
        path = self.target(optimizer)
        if self.store is None and path is not None:
            _refuse_existing(path)
        if self.store is None:
            self.store = self._open(optimizer)

    def _open(self, optimizer: Optimizer) -> LineageStore:
        if self.path is None:
            if optimizer.run_dir is not None:
                self.path = optimizer.run_dir / LINEAGE_NAME
            else:
                self._temporary = Path(tempfile.mkdtemp(prefix="qdmod-run-"))
                self.path = self._temporary / LINEAGE_NAME
        _refuse_existing(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        store = LineageStore(self.path, list(optimizer.task.descriptor_space.names))
        if self._temporary is not None:
            # Whichever goes first, close() or the store's collection, removes the folder.
            weakref.finalize(store, shutil.rmtree, self._temporary, ignore_errors=True)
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
            ids = strategy.population().ids
            assert ids is not None  # the population holds told rows, which have ids
            current = np.sort(ids)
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

    def config(self, optimizer: Optimizer) -> dict[str, Any]:
        """``lineage`` in the run's config: its ``path`` and ``genomes``.

        The path is relative to the run folder when the store is inside it, and None
        for the default (``run_dir/lineage.sqlite``) or a temporary store.
        """
        path = None
        run_dir = optimizer.run_dir
        if self.path is not None and not self.temporary:
            path = str(self.path)
            if run_dir is not None:
                try:
                    path = self.path.resolve().relative_to(run_dir.resolve()).as_posix()
                except ValueError:
                    pass
        if path == LINEAGE_NAME and run_dir is not None:
            path = None
        return {"lineage": {"path": path, "genomes": self.genomes}}

    def on_flush(self, optimizer: Optimizer) -> None:
        """Waits until every batch told so far is in the store (:meth:`flush`)."""
        self.flush()

    def on_close(self, optimizer: Optimizer) -> None:
        """Closes the store (:meth:`close`)."""
        self.close()

    @property
    def temporary(self) -> bool:
        """Whether the store is in a temporary directory (removed by :meth:`close`)."""
        return self._temporary is not None

    def flush(self) -> None:
        """Waits until every batch told so far is written to the store."""
        if self.store is not None:
            self.store.flush()

    def close(self) -> None:
        """Writes the queued batches and closes the store; removes a temporary one.

        Raises
        ------
        qdmod.lineage.LineageError
            If a queued batch could not be written (the store is closed all the same).
        """
        try:
            if self.store is not None:
                self.store.close()
        finally:
            if self._temporary is not None:
                shutil.rmtree(self._temporary, ignore_errors=True)


def _refuse_existing(path: Path) -> None:
    """Raises ``FileExistsError`` if ``path`` holds a lineage store (a non-empty file)."""
    if path.exists() and path.stat().st_size > 0:
        raise LineageExistsError(f"lineage store {path} already exists; "
                              "choose another run directory or lineage path")
