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
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sqlite3
import threading
import time
import warnings
import weakref
from collections import deque
from collections.abc import Callable, Generator, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.checks import check_int
from qdmod.errors import LineageError, UnknownIndividualError, one_line
from qdmod.individuals import NO_PARENT, Individuals
from qdmod.lineage.batch_rows import BatchRows, batch_columns, write_columns
from qdmod.lineage.batch_sql import failure
from qdmod.lineage.genomes import genome_text
from qdmod.lineage.legacy import _LegacyBatchError, migrate
from qdmod.lineage.schema import (
    EVENTS,
    NUMBERED_DESCRIPTORS_SCHEMA,
    SCHEMA_VERSION,
    check_descriptor_names,
    create_meta,
    create_tables,
    individual_columns,
    numbered_columns,
    quoted,
    rename_descriptor_columns,
)
from qdmod.lineage.stored_rows import (
    Columns,
    batch_column,
    batch_rows,
    depths,
    info_values,
    wal_mode,
)
from qdmod.lineage.writer import BackgroundWriter
from qdmod.lineage.writer_process import ProcessWriter, _WriterNotStarted, _WriterProcessError

if TYPE_CHECKING:
    import pandas as pd  # imported on first use: import qdmod stays cheap

#: The ``meta`` key of the checksum over the other ``meta`` entries.
META_CHECKSUM = "meta_sha256"
#: What to do about a damaged store: the end of every such message.
_ADVICE = "restore it from a copy, or re-run the run"
#: The ids SQLite can hold (its INTEGER is int64).
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
#: An "auto" store starts its writer process once its batches come faster than one per
#: this many seconds (a cheap task, where writing is a large share of a batch) ...
FAST_BATCH_SECONDS = 0.05
#: ... on average over this many batches in a row (those that come while it starts wait
#: in the pipe to it).
FAST_BATCHES = 3


def meta_checksum(entries: dict[str, str]) -> str:
    """The SHA-256 of the ``meta`` entries (key -> stored text), but ``meta_sha256``."""
    body = {k: v for k, v in entries.items() if k != META_CHECKSUM}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _has_info_table(db: sqlite3.Connection) -> bool:
    """Whether the store has the optional ``evaluation_info`` table (see its schema)."""
    return db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND "
                      "name = 'evaluation_info'").fetchone() is not None


def _names(value: Any) -> list[str]:
    """The ``descriptor_names`` meta entry, checked: a list of str."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"descriptor_names must be a list of str, got {value!r}")
    return value


class _Damaged(Exception):
    """A batch whose rows are not the rows it was written with (internal)."""

    def __init__(self, batch: int, problem: str) -> None:
        super().__init__(problem)
        self.batch, self.problem = batch, problem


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
        self._readonly = readonly
        self._closed = False
        self._cache: tuple[tuple[Any, ...], Columns] | None = None
        self._membership: str | None = None
        self._writer_kind = writer
        self._writer: BackgroundWriter | ProcessWriter | None = None
        self._arrivals: deque[float] = deque(maxlen=FAST_BATCHES + 1)  # "auto": when
        self._lock = threading.RLock()
        #: The ``individuals`` table's descriptor columns as the file names them: the
        #: descriptor names (schema 4), ``descriptor_0`` ... (a schema-3 store read-only).
        self._descriptor_columns: list[str] = []
        exists = self.path.exists() and self.path.stat().st_size > 0
        if readonly and not exists:
            raise LineageError(f"no lineage store at {self.path}")
        if not exists and descriptor_names is not None:  # before the file is made
            descriptor_names = check_descriptor_names(descriptor_names)
        try:
            if exists:
                self._db = self._open_existing()
            else:
                if descriptor_names is None:
                    raise ValueError("descriptor_names are needed to create a lineage store")
                self.descriptor_names = list(descriptor_names)
                self._descriptor_columns = list(self.descriptor_names)
                self._db = self._connect()
                with self._transaction():
                    create_meta(self._db, self.descriptor_names)
                    create_tables(self._db, self.descriptor_names)
                    self._seal_meta()
        except sqlite3.DatabaseError as exc:
            self._close_quietly()
            hint = " (is the disk full or the directory read-only?)" \
                if isinstance(exc, sqlite3.OperationalError) else ""
            raise LineageError(f"cannot open lineage store {self.path}: "
                               f"{one_line(exc)}{hint}") from None
        except (ValueError, TypeError) as exc:  # a meta entry that is not what it should be
            self._close_quietly()
            if descriptor_names is None and not exists:
                raise
            raise LineageError(f"{self.path} is not a usable qdmod lineage store: its meta "
                               f"table is malformed ({one_line(exc)}); {_ADVICE}") from None
        except LineageError:
            self._close_quietly()
            raise

    # -- connections -------------------------------------------------------------------

    def _connect(self) -> sqlite3.Connection:
        """A connection in autocommit mode (transactions are explicit)."""
        if self._readonly:
            # A WAL-mode file that no one has open (no -wal file: a closed store of an
            # older qdmod, or one a reader holds open while it closed) is opened as
            # immutable, since a plain read-only connection would create -wal and -shm.
            idle_wal = wal_mode(self.path) and not Path(f"{self.path}-wal").exists()
            uri = f"{self.path.resolve().as_uri()}?mode=ro{'&immutable=1' if idle_wal else ''}"
            return sqlite3.connect(uri, uri=True, isolation_level=None,
                                   check_same_thread=False)
        db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=NORMAL")
        return db

    def _open_existing(self) -> sqlite3.Connection:
        """Connects to the existing file, reads its meta and migrates an old schema."""
        db = self._db = self._connect()
        meta = self._read_meta()
        names = meta.get("descriptor_names")
        if names is None:
            raise LineageError(f"{self.path} is not a qdmod lineage store")
        self.descriptor_names = _names(json.loads(names))
        self._membership = json.loads(meta.get("membership", "null"))
        version = json.loads(meta.get("schema_version", "1"))
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise LineageError(f"{self.path} has lineage schema version {version!r}; this "
                               f"qdmod reads versions up to {SCHEMA_VERSION}: upgrade qdmod")
        self._descriptor_columns = list(self.descriptor_names)
        if version == NUMBERED_DESCRIPTORS_SCHEMA:
            if self._readonly:  # read under the old column names, the file left as it is
                self._descriptor_columns = numbered_columns(len(self.descriptor_names))
            else:
                self._rename_descriptor_columns()
        elif version < SCHEMA_VERSION:
            if self._readonly:  # read a migrated copy, leave the file as it is
                memory = sqlite3.connect(":memory:", isolation_level=None,
                                         check_same_thread=False)
                db.backup(memory)
                db.close()
                db = self._db = memory
            self._migrate()
        return db

    def _migrate(self) -> None:
        """Rewrites a store of schema 1 or 2 as schema 3 (in the current connection)."""
        try:
            migrate(self._db, self.descriptor_names, self._membership or "archive")
        except _LegacyBatchError as exc:
            raise LineageError(f"batch {exc.batch} of lineage store {self.path} {exc.problem}"
                               f": the file was changed after the run wrote it; "
                               f"{_ADVICE}") from None
        self._seal_meta()
        self._db.execute("COMMIT")

    def _rename_descriptor_columns(self) -> None:
        """Makes a schema-3 store one of schema 4: its descriptor columns renamed.

        One transaction; the rows and their checksums are unchanged, so a checkpoint
        written before still knows its store.
        """
        try:
            names = check_descriptor_names(self.descriptor_names)
        except ValueError as exc:
            raise LineageError(f"lineage store {self.path} cannot be migrated to schema "
                               f"{SCHEMA_VERSION}: {exc}") from None
        with self._writing("migrate"), self._transaction() as db:
            rename_descriptor_columns(db, names)
            db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)",
                       (json.dumps(SCHEMA_VERSION),))
            self._seal_meta()

    def _close_quietly(self) -> None:
        """Closes the connection of a store that failed to open (if it got one)."""
        db = getattr(self, "_db", None)
        if db is not None:
            with contextlib.suppress(sqlite3.Error):
                db.close()
        self._closed = True

    @property
    def _conn(self) -> sqlite3.Connection:
        if self._closed:  # queries after close() reopen the file
            self._closed = False
            self._db = self._open_existing()
        return self._db

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """One transaction on the store's connection: committed, or rolled back."""
        with self._lock:
            db = self._conn
            db.execute("BEGIN IMMEDIATE")
            try:
                yield db
            except BaseException:
                with contextlib.suppress(sqlite3.Error):
                    db.execute("ROLLBACK")
                raise
            db.execute("COMMIT")

    @contextlib.contextmanager
    def _reading(self) -> Iterator[sqlite3.Connection]:
        """The connection, once every queued batch is written; SQLite's errors named."""
        self.flush()
        try:
            with self._lock:
                yield self._conn
        except sqlite3.DatabaseError as exc:
            raise LineageError(f"lineage store {self.path} cannot be read: {one_line(exc)}; "
                               f"{_ADVICE}") from None

    @contextlib.contextmanager
    def _writing(self, what: str) -> Iterator[None]:
        """Turns SQLite's errors while writing into a LineageError naming the file."""
        try:
            yield
        except sqlite3.Error as exc:  # disk full, read-only or vanished file ...
            raise LineageError(
                f"could not {what} lineage store {self.path}: {one_line(exc)} (is the disk "
                "full or the directory read-only?); it is left as it was") from None

    # -- meta ----------------------------------------------------------------------------

    def _seal_meta(self) -> None:
        """Stores the checksum of the ``meta`` table (inside the caller's transaction)."""
        entries = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                         (META_CHECKSUM, json.dumps(meta_checksum(entries))))

    def _read_meta(self) -> dict[str, str]:
        try:
            entries = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as exc:
            raise LineageError(f"{self.path} is not a readable qdmod lineage store: "
                               f"{one_line(exc)}") from None
        sealed = entries.get(META_CHECKSUM)
        if sealed is not None and sealed != json.dumps(meta_checksum(entries)):
            raise LineageError(f"the meta table of lineage store {self.path} does not match "
                               f"its checksum: the file was changed after the run wrote it; "
                               f"{_ADVICE}")
        return {k: v for k, v in entries.items() if k != META_CHECKSUM}

    @property
    def meta(self) -> dict[str, Any]:
        """The ``meta`` table, JSON values decoded."""
        with self._reading():
            entries = self._read_meta()
        return {key: json.loads(value) for key, value in entries.items()}

    def set_meta(self, **values: Any) -> None:
        """Stores JSON-serialisable values in the ``meta`` table."""
        self._check_writable()
        if META_CHECKSUM in values:
            raise ValueError(f"{META_CHECKSUM!r} is the store's own meta entry")
        self.flush()
        with self._writing("write to"), self._transaction() as db:
            db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                           [(k, json.dumps(v, default=str)) for k, v in values.items()])
            self._seal_meta()
        if "membership" in values:
            self._membership = values["membership"]

    def _check_writable(self) -> None:
        if self._readonly:
            raise LineageError(f"lineage store {self.path} is not open for writing")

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
        self._check_writable()
        if membership not in EVENTS:
            raise ValueError(f"membership must be one of {sorted(EVENTS)}, got {membership!r}")
        columns = batch_columns(batch, batch_index, evaluation, entered, left, membership,
                                None if genomes is None else list(genomes),
                                copy=not isinstance(self._writer, ProcessWriter))  # pickles
        self._cache = None
        if membership != self._membership:  # once a run: sealed into meta before its rows
            self.set_meta(membership=membership)
        writer = self._current_writer()
        if isinstance(writer, ProcessWriter):
            try:
                writer.submit(columns)
            except _WriterNotStarted as exc:
                self._write_on_thread(writer, exc)
            except _WriterProcessError as exc:
                raise LineageError(str(exc)) from None
        else:
            writer.submit(self._job(columns))

    def _job(self, columns: dict[str, Any]) -> Callable[[], None]:
        """The writer thread's job for one batch."""
        def job() -> None:
            try:
                with self._lock:
                    write_columns(self._conn, [columns])
            except sqlite3.Error as exc:  # disk full, read-only or vanished file ...
                raise LineageError(failure(columns["batch"], self.path, exc)) from None

        return job

    def _write_on_thread(self, process: ProcessWriter, why: _WriterNotStarted) -> None:
        """The thread from now on, given the batches ``process`` had not been sent."""
        self._writer_kind = "thread"
        self._writer = None
        self._warn_thread(str(why))
        thread = self._current_writer()
        assert isinstance(thread, BackgroundWriter)
        for columns in process.unsent():
            thread.submit(self._job(columns))

    def _current_writer(self) -> BackgroundWriter | ProcessWriter:
        """The writer for the next batch: started, or moved from thread to process."""
        if self._writer_kind == "process" and not isinstance(self._writer, ProcessWriter):
            self._use(self._start_process())
        elif self._writer_kind == "auto" and not isinstance(self._writer, ProcessWriter):
            self._arrivals.append(time.monotonic())
            if len(self._arrivals) > FAST_BATCHES and \
                    self._arrivals[-1] - self._arrivals[0] < FAST_BATCHES * FAST_BATCH_SECONDS:
                self._use(self._start_process())
        if self._writer is None:
            self._writer = BackgroundWriter(f"qdmod lineage writer {self.path.name}")
            # A store never closed still writes its queued batches when it is
            # collected or the interpreter exits, and stops its thread (or process).
            weakref.finalize(self, self._writer.stop)
        return self._writer

    def _start_process(self) -> ProcessWriter | None:
        """A new writer process (None, and the thread from now on, if it cannot start)."""
        if not ProcessWriter.available():
            self._writer_kind = "thread"
            return None
        try:
            process = ProcessWriter(self.path)
        except OSError as exc:  # no interpreter to start, no processes left ...
            self._writer_kind = "thread"
            self._warn_thread(f"could not start ({one_line(exc)})")
            return None
        weakref.finalize(self, process.stop)
        return process

    def _use(self, process: ProcessWriter | None) -> None:
        """Makes ``process`` the writer, once the thread has written what it was given."""
        if process is not None:
            if self._writer is not None:  # the thread's batches first, then the process
                self._writer.close()
            self._writer = process

    def _warn_thread(self, what: str) -> None:
        warnings.warn(f"the lineage writer process of {self.path} {what}; its batches are "
                      "written on a thread", RuntimeWarning, stacklevel=4)

    def flush(self) -> None:
        """Waits until every queued batch is written.

        Raises
        ------
        LineageError
            If a batch could not be written (a full disk); the batches before it are
            in the file.
        """
        self._finish_writes("flush")

    def _finish_writes(self, how: str) -> None:
        """The writer's ``flush`` or ``close``, as a LineageError if it fails.

        A writer process that ended as it started hands its batches to the thread,
        which then does the same.
        """
        writer = self._writer
        if writer is None:
            return
        try:
            getattr(writer, how)()
        except _WriterNotStarted as exc:
            assert isinstance(writer, ProcessWriter)
            self._write_on_thread(writer, exc)
            getattr(self._current_writer(), how)()
        except _WriterProcessError as exc:
            raise LineageError(str(exc)) from None

    def truncate(self, batches: int) -> int:
        """Forgets every batch from index ``batches`` on (a resumed run rewrites them).

        Returns the number of batches removed, with their individuals and events, in
        one transaction.
        """
        batches = check_int("batches", batches, 0)
        self._check_writable()
        self.flush()
        with self._writing("drop the batches after the checkpoint from"), \
                self._transaction() as db:
            removed = db.execute("DELETE FROM batches WHERE batch >= ?", (batches,)).rowcount
            db.execute("DELETE FROM genomes WHERE id IN (SELECT id FROM individuals WHERE "
                       "batch >= ?)", (batches,))
            if _has_info_table(db):
                db.execute("DELETE FROM evaluation_info WHERE id IN (SELECT id FROM "
                           "individuals WHERE batch >= ?)", (batches,))
            db.execute("DELETE FROM individuals WHERE batch >= ?", (batches,))
            db.execute("DELETE FROM events WHERE batch >= ?", (batches,))
        self._cache = None
        return int(removed)

    def copy_to(self, path: str | Path) -> None:
        """A consistent copy of the store at ``path`` (SQLite's online backup).

        The copy is a plain rollback-journal file, as a closed store is.
        """
        with self._reading() as db:
            target = sqlite3.connect(Path(path))
            try:
                db.backup(target)
                target.execute("PRAGMA journal_mode=DELETE")
            finally:
                target.close()

    def close(self) -> None:
        """Writes the queued batches and closes the file (a plain file again, no WAL).

        Queries (and writes, for a store opened writable) still work afterwards: they
        reopen the file.

        Raises
        ------
        LineageError
            If a queued batch could not be written; the file is closed all the same.
        """
        if self._closed:
            return
        try:
            self._finish_writes("close")
        finally:
            self._writer = None
            if not self._readonly:
                with contextlib.suppress(sqlite3.Error):  # a reader has it open: stays WAL
                    self._db.execute("PRAGMA journal_mode=DELETE")
            with contextlib.suppress(sqlite3.Error):
                self._db.close()
            self._closed = True

    def __enter__(self) -> LineageStore:
        """The store, closed on leaving a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Closes the store (:meth:`close`) on leaving a ``with`` block."""
        self.close()

    # -- reading: batches and checksums ---------------------------------------------------

    @property
    def batches(self) -> int:
        """The number of batches recorded."""
        with self._reading() as db:
            return int(db.execute("SELECT COUNT(*) FROM batches").fetchone()[0])

    def batch_checksum(self, batch: int) -> str | None:
        """The stored checksum of batch ``batch`` (None: no such batch)."""
        batch = check_int("batch", batch, 0)
        with self._reading() as db:
            row = db.execute("SELECT checksum FROM batches WHERE batch = ?",
                             (batch,)).fetchone()
        return None if row is None else row[0]

    def knows_checksum(self, batch: int, checksum: str) -> bool:
        """Whether ``checksum`` is batch ``batch``'s, now or before the store was migrated.

        A checkpoint written before its store was migrated from schema 2 recorded the
        old checksum, which the migration keeps in ``batches.legacy_checksum``.
        """
        batch = check_int("batch", batch, 0)
        with self._reading() as db:
            row = db.execute("SELECT checksum, legacy_checksum FROM batches WHERE batch = ?",
                             (batch,)).fetchone()
        return row is not None and checksum in row

    def _checked(self, genomes: bool = False, batches: int | None = None,
                 first: int = 0) -> Generator[BatchRows, None, None]:
        """The stored batches from ``first`` (before ``batches`` if given), each checked.

        Raises
        ------
        LineageError
            Naming the file and the first batch that is missing, or whose rows do not
            match its checksum.
        """
        try:
            yield from self._batches(genomes, batches, first)
        except _Damaged as damage:
            raise LineageError(f"batch {damage.batch} of lineage store {self.path} "
                               f"{damage.problem}: the file was changed after the run wrote "
                               f"it; {_ADVICE}") from None
        except (ValueError, TypeError) as exc:
            raise LineageError(f"lineage store {self.path} holds a malformed row "
                               f"({one_line(exc)}); {_ADVICE}") from None

    def _batches(self, genomes: bool, upto: int | None, first: int) -> Iterator[BatchRows]:
        """:meth:`_checked`'s reading; raises :class:`_Damaged`."""
        d = len(self.descriptor_names)
        columns = ("i.id, IFNULL(i.parent_0, -1), IFNULL(i.parent_1, -1), i.birth, i.batch, "
                   "i.fitness, " + "".join(f"i.{quoted(c)}, "
                                           for c in self._descriptor_columns)
                   + "i.status, i.operator, i.error" + (", g.genome" if genomes else ""))
        join = " LEFT JOIN genomes g ON g.id = i.id" if genomes else ""
        limit = "" if upto is None else f" AND batch < {int(upto)}"
        with self._reading() as db:
            info = _has_info_table(db)
            if info:
                columns += ", e.info"
                join += " LEFT JOIN evaluation_info e ON e.id = i.id"
            start_id = db.execute("SELECT MIN(first_id) FROM batches WHERE batch >= ?",
                                  (first,)).fetchone()[0]
            previous = None
            if first > 0:
                row = db.execute("SELECT checksum FROM batches WHERE batch = ?",
                                 (first - 1,)).fetchone()
                previous = None if row is None else row[0]
            people = db.execute(f"SELECT {columns} FROM individuals i{join} WHERE i.id >= ? "
                                f"ORDER BY i.id", (start_id if start_id is not None else 0,))
            events = db.cursor().execute(
                "SELECT id, event FROM events WHERE batch >= ? ORDER BY rowid", (first,))
            heads = db.cursor().execute(
                "SELECT batch, evaluation, size, events, genomes_sha256, checksum FROM "
                f"batches WHERE batch >= ?{limit} ORDER BY batch", (first,))
            membership = self._membership or "archive"
            enter = EVENTS[membership][0]
            expected = first
            vocabulary: dict[Any, Any] = {}
            for b, evaluation, size, n_events, genomes_sha256, checksum in heads:
                if b != expected:
                    raise _Damaged(expected, f"is missing (the next is {b})")
                rows = people.fetchmany(size) if size else []
                changes = events.fetchmany(n_events) if n_events else []
                batch = batch_rows(b, evaluation, rows, changes, d, enter, genomes,
                                   vocabulary, info)
                if len(batch) != size or len(changes) != n_events \
                        or (len(batch) and (batch_column(rows) != b)):
                    raise _Damaged(b, "does not match its checksum")
                if genomes:
                    read = batch.genomes_sha256()
                    if read != genomes_sha256:
                        raise _Damaged(b, "does not match its checksum (its genomes)")
                if batch.checksum(previous, genomes_sha256) != checksum:
                    raise _Damaged(b, "does not match its checksum")
                previous = checksum
                expected += 1
                yield batch
            if upto is None and (people.fetchone() is not None
                                 or events.fetchone() is not None):
                raise _Damaged(expected, "is missing (rows of it are stored)")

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
        if batches is not None:
            batches = check_int("batches", batches, 0)
        count = sum(1 for _ in self._checked(genomes=True, batches=batches))
        if batches is not None and count < batches:
            raise LineageError(f"lineage store {self.path} holds {count} batches, not the "
                               f"{batches} expected: batches were removed after the run "
                               f"wrote them; {_ADVICE}")
        return count

    # -- reading: tables ------------------------------------------------------------------

    def columns(self, genomes: bool = False) -> Columns:
        """Every recorded individual and event as arrays, each batch checked.

        The fast path for analysis; cached until the next write. ``genomes=True`` also
        reads (and checks) the genomes' texts.
        """
        with self._reading() as db:
            key = (db.execute("SELECT COUNT(*), (SELECT checksum FROM batches ORDER BY batch "
                              "DESC LIMIT 1) FROM batches").fetchone(), genomes)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        parts: dict[str, list[np.ndarray]] = {name: [] for name in Columns.__dataclass_fields__}
        for batch in self._checked(genomes=genomes):
            n = len(batch)
            for name in ("ids", "parents", "births", "fitness", "descriptors", "status",
                         "operators", "errors"):
                parts[name].append(getattr(batch, name))
            parts["batches"].append(np.full(n, batch.batch, dtype=np.int64))
            texts = np.full(n, None, dtype=object)
            if batch.genomes is not None:
                texts[:] = [genome_text(blob) for blob in batch.genomes]
            parts["genomes"].append(texts)
            came = len(batch.entered)
            parts["event_ids"].append(np.concatenate([batch.entered, batch.left]))
            parts["event_evaluations"].append(
                np.full(came + len(batch.left), batch.evaluation, dtype=np.int64))
            parts["event_batches"].append(
                np.full(came + len(batch.left), batch.batch, dtype=np.int64))
            parts["event_entered"].append(np.arange(came + len(batch.left)) < came)
        d = len(self.descriptor_names)
        empty = {"parents": np.empty((0, 2), np.int64), "descriptors": np.empty((0, d)),
                 "fitness": np.empty(0), "event_entered": np.empty(0, bool),
                 "status": np.empty(0, object), "operators": np.empty(0, object),
                 "errors": np.empty(0, object), "genomes": np.empty(0, object)}
        columns = Columns(**{
            name: np.concatenate(values) if values else empty.get(name, np.empty(0, np.int64))
            for name, values in parts.items()})
        self._cache = (key, columns)
        return columns

    def _frame(self, rows: np.ndarray | slice, columns: Columns, genomes: bool) -> pd.DataFrame:
        import pandas as pd
        frame: dict[str, Any] = {
            "id": columns.ids[rows],
            "parent_0": columns.parents[rows, 0],
            "parent_1": columns.parents[rows, 1],
            "operator": columns.operators[rows],
            "birth": columns.births[rows],
            "batch": columns.batches[rows],
            "fitness": columns.fitness[rows],
        }
        for j, name in enumerate(self.descriptor_names):
            frame[name] = columns.descriptors[rows, j]
        frame["status"] = columns.status[rows]
        frame["error"] = columns.errors[rows]
        if genomes:
            frame["genome"] = columns.genomes[rows]
        return pd.DataFrame(frame)

    def individuals(self, genomes: bool = False) -> pd.DataFrame:
        """Every recorded individual, by id: one row each, parents -1 where none."""
        return self._frame(slice(None), self.columns(genomes=genomes), genomes)

    def individual(self, id_: int, genomes: bool = True) -> pd.Series:
        """One individual's row, its batch checked; ``KeyError`` if it was never recorded.

        ``TypeError`` if ``id_`` is not an integer. An individual whose evaluation
        returned info (:attr:`qdmod.task.Evaluations.info`) has it under ``"info"``, a
        dict: name -> float, or list of floats for an ``(n, k)`` column, NaN where the
        task gave NaN; the others have no ``"info"`` entry.
        """
        import pandas as pd
        id_ = check_int("id_", id_)
        if not _INT64_MIN <= id_ <= _INT64_MAX:  # no id is; SQLite could not even look
            raise UnknownIndividualError(f"individual {id_} is not in {self.path}")
        with self._reading() as db:
            found = db.execute("SELECT batch FROM individuals WHERE id = ?", (id_,)).fetchone()
            if found is None:  # in no batch, or its row (or the table's index) was damaged
                found = db.execute("SELECT batch FROM batches WHERE first_id <= ? AND "
                                   "last_id >= ?", (id_, id_)).fetchone()
                if found is None:
                    raise UnknownIndividualError(f"individual {id_} is not in {self.path}")
        batch = int(found[0]) if isinstance(found[0], int) else -1
        reading = self._checked(genomes=genomes, first=max(batch, 0))
        try:
            found_batches = [next(reading)] if batch >= 0 else []
        except StopIteration:
            found_batches = []
        finally:
            reading.close()
        if not found_batches or found_batches[0].batch != batch:
            raise LineageError(f"individual {id_} of lineage store {self.path} belongs to no "
                               f"recorded batch: the file was changed after the run wrote "
                               f"it; {_ADVICE}")
        checked = found_batches[0]
        rows = np.flatnonzero(checked.ids == id_)
        if not len(rows):  # its batch is intact, and does not hold it
            raise UnknownIndividualError(f"individual {id_} is not in {self.path}")
        row = int(rows[0])
        series: dict[str, Any] = {
            "id": id_, "parent_0": int(checked.parents[row, 0]),
            "parent_1": int(checked.parents[row, 1]), "operator": checked.operators[row],
            "birth": int(checked.births[row]), "batch": batch,
            "fitness": float(checked.fitness[row]),
            **{name: float(checked.descriptors[row, j])
               for j, name in enumerate(self.descriptor_names)},
            "status": checked.status[row], "error": checked.errors[row],
        }
        if genomes:
            series["genome"] = (None if checked.genomes is None
                                else genome_text(checked.genomes[row]))
        text = None if checked.info is None else checked.info[row]
        if text is not None:
            series["info"] = info_values(text)
        return pd.Series(series, name=0)

    def evaluation_info(self) -> pd.DataFrame:
        """Every recorded individual's info, each batch checked: a row per individual.

        The frame is indexed by ``id`` (ascending), with a column per info name
        (:attr:`qdmod.task.Evaluations.info`): floats for an ``(n,)`` column, and for
        an ``(n, k)`` column a list of ``k`` floats per row (``np.stack(frame[name])``
        makes the array again), NaN where the task gave NaN or an individual's batch
        lacked the name. Individuals whose evaluation returned no info are not in it;
        a store without info gives an empty frame.
        """
        import pandas as pd
        ids: list[int] = []
        records: list[dict[str, Any]] = []
        for batch in self._checked():
            if batch.info is None:
                continue
            for id_, text in zip(batch.ids.tolist(), batch.info, strict=True):
                if text is not None:
                    ids.append(id_)
                    records.append(info_values(text))
        frame = pd.DataFrame.from_records(records, index=pd.Index(ids, dtype=np.int64,
                                                                  name="id"))
        return frame

    def events(self) -> pd.DataFrame:
        """Every membership event, batch by batch (entering before leaving)."""
        import pandas as pd
        columns = self.columns()
        enter, leave = EVENTS[self._membership or "archive"]
        return pd.DataFrame({
            "evaluation": columns.event_evaluations,
            "batch": columns.event_batches,
            "id": columns.event_ids,
            "event": np.where(columns.event_entered, enter, leave),
        })

    def _select(self, sql: str, params: Sequence[Any], genomes: bool,
                extra: Sequence[str] = ()) -> pd.DataFrame:
        """The individuals a query selects, as :meth:`individuals` gives them.

        ``sql`` is a query whose ``{columns}`` placeholder becomes the individuals'
        columns of the table aliased ``i`` (and the genome), followed by the ``extra``
        ones, and whose ``{genomes}`` placeholder (after the ``FROM`` clause that
        joins ``i``) becomes the join of the genomes, when they are asked for.
        """
        import pandas as pd
        names = [*individual_columns(self._descriptor_columns),
                 *(["genome"] if genomes else [])]
        selected = ", ".join(f"{'g' if c == 'genome' else 'i'}.{quoted(c)}" for c in names)
        join = "LEFT JOIN genomes g ON g.id = i.id" if genomes else ""
        with self._reading() as db:
            rows = db.execute(sql.format(columns=selected, genomes=join),
                              tuple(params)).fetchall()
        width = len(names) + len(extra)
        values = list(zip(*rows, strict=True)) if rows else [()] * width
        frame: dict[str, Any] = {}
        for name, column in zip([*names, *extra], values, strict=True):
            if name in ("parent_0", "parent_1"):
                frame[name] = np.array([NO_PARENT if v is None else v for v in column],
                                       dtype=np.int64)
            elif name in ("id", "birth", "batch", *extra):
                frame[name] = np.array(column, dtype=np.int64)
            elif name == "fitness" or name in self._descriptor_columns:
                frame[name] = np.array(column, dtype=np.float64)
            elif name == "genome":
                frame[name] = np.array([genome_text(v) for v in column], dtype=object)
            else:
                frame[name] = np.array(column, dtype=object)
        out = pd.DataFrame(frame)
        return out.rename(columns=dict(zip(self._descriptor_columns, self.descriptor_names,
                                           strict=True)))

    def population_at(self, evaluation: int, genomes: bool = False) -> pd.DataFrame:
        """The population (or archive) once ``evaluation`` evaluations were done.

        Members whose last event up to ``evaluation`` is an entering one, by id, with
        the column ``entered`` (evaluation count when the member entered). One SQL
        query: the last event of each id up to ``evaluation`` (events are stored in
        the order they happened), then the members' rows by primary key.
        """
        evaluation = check_int("evaluation", evaluation)
        enter = EVENTS[self._membership or "archive"][0]
        sql = """
            SELECT {columns}, e.evaluation
            FROM events e JOIN individuals i ON i.id = e.id {genomes}
            WHERE e.rowid IN (SELECT MAX(rowid) FROM events WHERE evaluation <= ?
                              GROUP BY id)
              AND e.event = ?
            ORDER BY i.id
        """
        return self._select(sql, (evaluation, enter), genomes, extra=["entered"])

    @property
    def evaluations(self) -> int:
        """Evaluations recorded (that of the last batch; 0 when empty)."""
        with self._reading() as db:
            value = db.execute("SELECT MAX(evaluation) FROM batches").fetchone()[0]
        return 0 if value is None else int(value)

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
        id_ = check_int("id_", id_)
        if not _INT64_MIN <= id_ <= _INT64_MAX:
            raise UnknownIndividualError(f"individual {id_} is not in {self.path}")
        sql = """
            WITH RECURSIVE ancestors AS (
                SELECT * FROM individuals WHERE id = ?
                UNION SELECT p.* FROM ancestors a JOIN individuals p ON p.id = a.parent_0
                UNION SELECT p.* FROM ancestors a JOIN individuals p ON p.id = a.parent_1
            )
            SELECT {columns} FROM ancestors i {genomes}
        """
        frame = self._select(sql, (id_,), genomes)
        if not (frame["id"] == id_).any():
            raise UnknownIndividualError(f"individual {id_} is not in {self.path}")
        depth = depths(id_, frame["id"].to_numpy(), frame["parent_0"].to_numpy(),
                        frame["parent_1"].to_numpy())
        frame["depth"] = depth
        return frame.sort_values(["depth", "id"], kind="stable").reset_index(drop=True)

    def __len__(self) -> int:
        """The number of individuals recorded, over all batches."""
        with self._reading() as db:
            value = db.execute("SELECT SUM(size) FROM batches").fetchone()[0]
        return 0 if value is None else int(value)

    def __repr__(self) -> str:
        """The store as ``LineageStore('path')``."""
        return f"LineageStore({str(self.path)!r})"
