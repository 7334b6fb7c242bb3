"""The lineage store: every individual of a run and its membership events, in SQLite.

One file per run (the tables: :mod:`qdmod.lineage.schema`): a row per individual and
per membership event, written batch by batch, so that any SQL client can query a
finished or a running run (``sqlite3 lineage.sqlite 'select count(*) from
individuals'``). Genomes are stored zlib-compressed (:mod:`qdmod.lineage.genomes`), and
the per-evaluation info a task returns (:attr:`qdmod.task.Evaluations.info`) as a JSON
object per individual, in the optional ``evaluation_info`` table
(:meth:`evaluation_info`).

Writing. Each batch is one transaction, run on a thread of the store's own
(:class:`~qdmod.lineage.writer.BackgroundWriter`) beside the optimiser; :meth:`flush`
waits for it, and every read flushes first. A run killed at any moment leaves a store
that opens and holds every batch committed before the kill. While a store is open for
writing it is in WAL mode; :meth:`close` turns it back to a plain rollback-journal file,
so that a reader of a finished run (opened with ``readonly=True``, or any SQLite client)
leaves no ``-wal`` or ``-shm`` file behind.

Integrity. Every batch is stored with a checksum: the SHA-256 of its rows as stored,
chained to the checksum of the batch before it
(:meth:`~qdmod.lineage.batch_rows.BatchRows.checksum`), so a changed, removed or
reordered row breaks the chain from its batch on. Reads of whole tables
(:meth:`columns`, :meth:`individuals`, :meth:`events`) check every batch as they read
it, :meth:`individual` checks the batch of the individual, :meth:`verify` checks all of
them with their genomes, and :meth:`qdmod.Optimizer.resume` checks the batches up to its
checkpoint against the checksum the checkpoint recorded. :meth:`ancestry` and
:meth:`population_at` are SQL queries over the rows and check nothing. The ``meta``
table is sealed the same way (``meta_sha256``).

Older stores. A store of schema 1 or 2 (a row per batch, its columns packed) is
migrated when opened: in place when opened for writing, in memory when read-only
(:mod:`qdmod.lineage.legacy`). A store of schema 3 (descriptor columns ``descriptor_0``
...) has its descriptor columns renamed to the descriptor names when opened for
writing, and is read under its old column names, file untouched, when read-only.

Parts. A store is three objects behind its methods: its file
(:class:`~qdmod.lineage.store_file.StoreFile`: opened or created, migrated, its
connection and ``meta``), the choice of its writer
(:class:`~qdmod.lineage.writer_choice.WriterChoice`) and its reads
(:class:`~qdmod.lineage.store_queries.StoreQueries`, checked by
:mod:`qdmod.lineage.store_checks`).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.checks import check_int
from qdmod.errors import LineageError
from qdmod.individuals import Individuals
from qdmod.lineage.batch_rows import batch_columns, write_columns
from qdmod.lineage.batch_sql import failure
from qdmod.lineage.schema import EVENTS
from qdmod.lineage.store_file import META_CHECKSUM, StoreFile, meta_checksum
from qdmod.lineage.store_queries import StoreQueries
from qdmod.lineage.stored_rows import Columns
from qdmod.lineage.writer_choice import WriterChoice

if TYPE_CHECKING:
    import pandas as pd  # imported on first use: import qdmod stays cheap

__all__ = ["FAST_BATCHES", "FAST_BATCH_SECONDS", "META_CHECKSUM", "LineageStore",
           "meta_checksum"]

#: An "auto" store starts its writer process once its batches come faster than one per
#: this many seconds (a cheap task, where writing is a large share of a batch) ...
FAST_BATCH_SECONDS = 0.05
#: ... on average over this many batches in a row (those that come while it starts wait
#: in the pipe to it).
FAST_BATCHES = 3


class LineageStore:
    """An SQLite lineage file, for writing during a run and for queries afterwards.

    Parameters
    ----------
    path : str or Path
        The SQLite file. Created (with its schema) if missing.
    descriptor_names : sequence of str, optional
        Required when creating a new store: the names of its descriptor columns (in
        SQL and in the DataFrames read from it), e.g. ``("rect_modules",
        "servo_modules")``; ``ValueError`` if one is empty, repeated or the name of a
        fixed column (:func:`qdmod.lineage.schema.check_descriptor_names`).
    readonly : bool
        Open an existing store for queries only.
    writer : {"auto", "thread", "process"}
        Where batches are written: on a thread of the store's own, in a child process
        (:mod:`qdmod.lineage.writer_process`, POSIX; elsewhere the thread), or
        "auto" (the default): on the thread until batches come faster than one per
        :data:`FAST_BATCH_SECONDS` over :data:`FAST_BATCHES` batches, then in the
        process. A run of a costly task (a robot batch takes seconds) never starts one;
        on the 100-D sphere the thread adds about 60 % to the run time, the process
        about 7 % (``benchmarks/results/lineage-scale.md``).
    """

    def __init__(
        self,
        path: str | Path,
        descriptor_names: Sequence[str] | None = None,
        readonly: bool = False,
        writer: str = "auto",
    ) -> None:
        if writer not in ("auto", "thread", "process"):
            raise ValueError(f"writer must be 'auto', 'thread' or 'process', got {writer!r}")
        self.path = Path(path)
        self._file = StoreFile(self.path, descriptor_names, readonly)
        # The writers hold the store weakly and make its thread's jobs with _job, which
        # hold it until they have run; the reads wait for the writers.
        self._writers = WriterChoice(self, LineageStore._job, self.path, writer,
                                     FAST_BATCH_SECONDS, FAST_BATCHES)
        self._queries = StoreQueries(self._file, self._writers.flush)

    @property
    def descriptor_names(self) -> list[str]:
        """The descriptor names: columns of the ``individuals`` table and of the frames."""
        return self._file.descriptor_names

    @descriptor_names.setter
    def descriptor_names(self, names: list[str]) -> None:
        self._file.descriptor_names = names

    # -- meta ----------------------------------------------------------------------------

    @property
    def meta(self) -> dict[str, Any]:
        """The ``meta`` table, JSON values decoded."""
        with self._queries.reading():
            entries = self._file.read_meta()
        return {key: json.loads(value) for key, value in entries.items()}

    def set_meta(self, **values: Any) -> None:
        """Stores JSON-serialisable values in the ``meta`` table."""
        self._file.check_writable()
        if META_CHECKSUM in values:
            raise ValueError(f"{META_CHECKSUM!r} is the store's own meta entry")
        self.flush()
        self._file.write_meta(values)

    # -- writing -------------------------------------------------------------------------

    def write_batch(
        self,
        batch: Individuals,
        batch_index: int,
        evaluation: int,
        entered: np.ndarray,
        left: np.ndarray,
        membership: str = "archive",
        genomes: Sequence[str] | None = None,
    ) -> None:
        """Queues an evaluated batch and the membership changes it caused for writing.

        The batch is written whole by the store's writer, its thread or its process (in
        one transaction, with any batches waiting behind it); every read, :meth:`flush`
        and :meth:`close` wait for it. Here the
        batch is only checked and its arrays copied (or pickled for the process), so the
        caller may reuse them; the writer orders and normalises the rows, compresses the
        genomes and computes the checksum.

        Parameters
        ----------
        batch : Individuals
            The evaluated batch (with ids and births).
        batch_index : int
        evaluation : int
            Evaluations done once the batch was told.
        entered, left : numpy.ndarray
            Ids that entered / left the population or archive at this batch.
        membership : {"archive", "population"}
            Names the events (stored once in ``meta``).
        genomes : sequence of str, optional
            One serialised genome per row; None stores no genomes.

        Raises
        ------
        LineageError
            If an earlier batch could not be written (a full disk): nothing is written
            after it.
        """
        self._file.check_writable()
        if membership not in EVENTS:
            raise ValueError(f"membership must be one of {sorted(EVENTS)}, got {membership!r}")
        columns = batch_columns(batch, batch_index, evaluation, entered, left, membership,
                                None if genomes is None else list(genomes),
                                copy=not self._writers.in_process)  # pickled for it
        self._queries.clear_cache()
        if membership != self._file.membership:  # once a run: sealed into meta before its rows
            self.set_meta(membership=membership)
        self._writers.submit(columns)

    def _job(self, columns: dict[str, Any]) -> Callable[[], None]:
        """The writer thread's job for one batch (it holds the store until it has run)."""
        def job() -> None:
            try:
                with self._file.lock:
                    write_columns(self._file.conn, [columns])
            except sqlite3.Error as exc:  # disk full, read-only or vanished file ...
                raise LineageError(failure(columns["batch"], self.path, exc)) from None

        return job

    def flush(self) -> None:
        """Waits until every queued batch is written.

        Raises
        ------
        LineageError
            If a batch could not be written (a full disk); the batches before it are
            in the file.
        """
        self._writers.flush()

    def truncate(self, batches: int) -> int:
        """Forgets every batch from index ``batches`` on (a resumed run rewrites them).

        Returns the number of batches removed, with their individuals and events, in
        one transaction.
        """
        batches = check_int("batches", batches, 0)
        self._file.check_writable()
        self.flush()
        removed = self._file.drop_batches(batches)
        self._queries.clear_cache()
        return removed

    def copy_to(self, path: str | Path) -> None:
        """A consistent copy of the store at ``path`` (SQLite's online backup).

        The copy is a plain rollback-journal file, as a closed store is.
        """
        self._queries.copy_to(path)

    def close(self) -> None:
        """Writes the queued batches and closes the file (a plain file again, no WAL).

        Queries (and writes, for a store opened writable) still work afterwards: they
        reopen the file.

        Raises
        ------
        LineageError
            If a queued batch could not be written; the file is closed all the same.
        """
        if self._file.closed:
            return
        try:
            self._writers.close()
        finally:
            self._file.close()

    def __enter__(self) -> LineageStore:
        """The store, closed on leaving a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Closes the store (:meth:`close`) on leaving a ``with`` block."""
        self.close()

    # -- reading: batches and checksums (qdmod.lineage.store_queries) --------------------

    @property
    def batches(self) -> int:
        """The number of batches recorded."""
        return self._queries.batches()

    def batch_checksum(self, batch: int) -> str | None:
        """The stored checksum of batch ``batch`` (None: no such batch)."""
        return self._queries.batch_checksum(batch)

    def knows_checksum(self, batch: int, checksum: str) -> bool:
        """Whether ``checksum`` is batch ``batch``'s, now or before the store was migrated.

        A checkpoint written before its store was migrated from schema 2 recorded the
        old checksum, which the migration keeps in ``batches.legacy_checksum``.
        """
        return self._queries.knows_checksum(batch, checksum)

    def verify(self, batches: int | None = None) -> int:
        """Checks the checksums of the stored batches (the first ``batches`` if given).

        Reads every row, genomes included.

        Parameters
        ----------
        batches : int, optional
            Check batches ``0 .. batches - 1`` only (and that they are all there).

        Returns
        -------
        int
            The number of batches checked.

        Raises
        ------
        LineageError
            Naming the file and the first batch that is missing or does not match its
            checksum.
        """
        return self._queries.verify(batches)

    # -- reading: tables -----------------------------------------------------------------

    def columns(self, genomes: bool = False) -> Columns:
        """Every recorded individual and event as arrays, each batch checked.

        The fast path for analysis; cached until the next write. ``genomes=True`` also
        reads (and checks) the genomes' texts.
        """
        return self._queries.columns(genomes)

    def individuals(self, genomes: bool = False) -> pd.DataFrame:
        """Every recorded individual, by id: one row each, parents -1 where none."""
        return self._queries.individuals(genomes)

    def individual(self, id_: int, genomes: bool = True) -> pd.Series:
        """One individual's row, its batch checked; ``KeyError`` if it was never recorded.

        ``TypeError`` if ``id_`` is not an integer. An individual whose evaluation
        returned info (:attr:`qdmod.task.Evaluations.info`) has it under ``"info"``, a
        dict: name -> float, or list of floats for an ``(n, k)`` column, NaN where the
        task gave NaN; the others have no ``"info"`` entry.
        """
        return self._queries.individual(id_, genomes)

    def evaluation_info(self) -> pd.DataFrame:
        """Every recorded individual's info, each batch checked: a row per individual.

        The frame is indexed by ``id`` (ascending), with a column per info name
        (:attr:`qdmod.task.Evaluations.info`): floats for an ``(n,)`` column, and for
        an ``(n, k)`` column a list of ``k`` floats per row (``np.stack(frame[name])``
        makes the array again), NaN where the task gave NaN or an individual's batch
        lacked the name. Individuals whose evaluation returned no info are not in it;
        a store without info gives an empty frame.
        """
        return self._queries.evaluation_info()

    def events(self) -> pd.DataFrame:
        """Every membership event, batch by batch (entering before leaving)."""
        return self._queries.events()

    # -- reading: SQL queries ------------------------------------------------------------

    def population_at(self, evaluation: int, genomes: bool = False) -> pd.DataFrame:
        """The population (or archive) once ``evaluation`` evaluations were done.

        Members whose last event up to ``evaluation`` is an entering one, by id, with
        the column ``entered`` (evaluation count when the member entered). One SQL
        query: the last event of each id up to ``evaluation`` (events are stored in
        the order they happened), then the members' rows by primary key.
        """
        return self._queries.population_at(evaluation, genomes)

    @property
    def evaluations(self) -> int:
        """Evaluations recorded (that of the last batch; 0 when empty)."""
        return self._queries.evaluations()

    def final_population(self, genomes: bool = False) -> pd.DataFrame:
        """The population after the last recorded batch."""
        return self.population_at(self.evaluations, genomes=genomes)

    def ancestry(self, id_: int, genomes: bool = False) -> pd.DataFrame:
        """The individual and all its ancestors (through both parents), with their depth.

        A recursive SQL query over the ``individuals`` table's primary key: each
        ancestor's row is looked up once, from its child. ``depth`` is the number of
        generations back along the shortest path (0 for the individual itself). Shared
        ancestors appear once. Parents are -1 where there is none. Ordered by depth,
        then id.
        """
        return self._queries.ancestry(id_, genomes)

    def __len__(self) -> int:
        """The number of individuals recorded, over all batches."""
        return self._queries.count()

    def __repr__(self) -> str:
        """The store as ``LineageStore('path')``."""
        return f"LineageStore({str(self.path)!r})"
