"""The lineage store: every individual of a run and its membership events, in SQLite.

One file per run, in WAL mode, one transaction per batch: a run killed at any moment
leaves a store that opens and holds every batch committed before the kill.

Every batch is stored with a checksum: the SHA-256 of its row as stored, chained to the
checksum of the batch before it (:func:`row_checksum`), so a changed, removed or
reordered batch breaks the chain from there on. Every read of the batches checks them,
:meth:`LineageStore.verify` checks them all, and :meth:`qdmod.Optimizer.resume` checks the
batches up to its checkpoint against the checksum the checkpoint recorded, so a store
replaced by another run's is noticed too. The ``meta`` table is sealed the same way
(``meta_sha256``). A store written before checksums (schema version 1) is read without
the check; writing to it adds the column, and the batches written from then on have one.

Writing a row per individual costs SQLite a few microseconds each, more than a cheap
task's whole evaluation, so the run writes one row per *batch* (table ``batches``),
its columns as packed arrays. For SQL, :meth:`LineageStore.materialize` unpacks them
into one row per individual (``individuals``) and per membership event (``events``);
queries that need SQL (:meth:`LineageStore.ancestry`) materialise on demand, and
everything else reads the packed batches directly.

Tables
------
``meta(key TEXT PRIMARY KEY, value TEXT)``
    JSON values: ``schema_version``, ``descriptor_names``, ``strategy``,
    ``membership`` ("archive" or "population"), ``config`` (the run's configuration),
    ``materialized_batches`` (how many batches ``individuals``/``events`` hold), and
    ``meta_sha256``, the SHA-256 of all the others (:func:`meta_checksum`).
``batches``
    ``(batch, evaluation, size, ids, parents, births, fitness, descriptors, status,
    operators, errors, genomes, entered, left, checksum)``: int64/float64 arrays as raw
    little-endian bytes; status as int8 codes of :data:`STATUS_CODES`; operators as
    JSON ``[vocabulary, hex of int64 codes]``; genomes as a JSON list; errors as a
    JSON object {row: text}; ``entered``/``left`` the ids that entered / left the
    population or archive at that batch; ``checksum`` that of :func:`row_checksum`
    (NULL in batches written before schema version 2).
``individuals`` (materialised)
    ``id``, ``parent_0``, ``parent_1`` (NULL for none), ``operator``, ``birth``,
    ``batch``, ``fitness`` (NULL when failed), ``descriptor_0`` ..., ``status``,
    ``error``, ``genome`` (NULL when genomes are not stored).
``events`` (materialised)
    ``(evaluation, batch, id, event)``: "inserted" into / "replaced" in an archive,
    "survived" into / "removed" from a population, once ``evaluation`` evaluations
    were done.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sqlite3
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.checks import check_int
from qdmod.errors import QdmodError, one_line
from qdmod.individuals import NO_PARENT, Individuals

#: 2 added the batch checksums and ``meta_sha256``; version 1 stores are read too.
SCHEMA_VERSION = 2
#: The ``meta`` key of the checksum over the other ``meta`` entries.
META_CHECKSUM = "meta_sha256"
#: What to do about a damaged store: the end of every such message.
_ADVICE = "restore it from a copy, or re-run the run"
#: Event names by membership kind: (entering, leaving).
EVENTS = {"archive": ("inserted", "replaced"), "population": ("survived", "removed")}
#: Status names by their int8 code in ``batches.status``.
STATUS_CODES = ("ok", "failed", "unstable")
_STATUS_INDEX = {name: code for code, name in enumerate(STATUS_CODES)}

_BATCH_COLUMNS = ("batch", "evaluation", "size", "ids", "parents", "births", "fitness",
                  "descriptors", "status", "operators", "errors", "genomes", "entered",
                  "left")


class LineageError(QdmodError, RuntimeError):
    """A lineage file that cannot be opened or does not hold a qdmod lineage.

    A :class:`~qdmod.errors.QdmodError` and, as before, a ``RuntimeError``.
    """


def row_checksum(previous: str | None, row: Sequence[Any]) -> str:
    """The checksum of a batch: SHA-256 of its stored row, chained to the batch before it.

    Parameters
    ----------
    previous : str or None
        The checksum of the batch before (None for the first batch, or one stored
        without a checksum).
    row : sequence
        The batch's values as stored, in the order of the ``batches`` columns (without
        ``checksum``): ints, bytes, str or None.

    Returns
    -------
    str
        64 hex digits.
    """
    digest = hashlib.sha256(b"qdmod.lineage.batch\0")
    digest.update((previous or "").encode() + b"\0")
    for value in row:
        if value is None:
            digest.update(b"N")
            continue
        if isinstance(value, bool | int):
            kind, data = b"I", str(int(value)).encode()
        elif isinstance(value, float):
            kind, data = b"F", repr(value).encode()
        elif isinstance(value, str):
            kind, data = b"T", value.encode()
        else:
            kind, data = b"B", bytes(value)
        digest.update(kind + len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()


def meta_checksum(entries: dict[str, str]) -> str:
    """The SHA-256 of the ``meta`` entries (key -> stored text), but ``meta_sha256``."""
    body = {k: v for k, v in entries.items() if k != META_CHECKSUM}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()



def _names(value: Any) -> list[str]:
    """The ``descriptor_names`` meta entry, checked: a list of str."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"descriptor_names must be a list of str, got {value!r}")
    return value


def _pack(array: np.ndarray, dtype: type) -> bytes:
    return np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()


def _unpack(blob: bytes, dtype: type) -> np.ndarray:
    return np.frombuffer(blob, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype)


@dataclass(frozen=True)
class Columns:
    """Every recorded individual and event, as arrays (row ``i`` of each is one individual).

    Attributes
    ----------
    ids, parents, births, batches : numpy.ndarray
        ``(n,)``, ``(n, 2)``, ``(n,)``, ``(n,)`` int64.
    fitness : numpy.ndarray
        ``(n,)`` float64, NaN where the evaluation failed.
    descriptors : numpy.ndarray
        ``(n, d)`` float64.
    status, operators, errors, genomes : numpy.ndarray
        ``(n,)`` object.
    event_ids, event_evaluations, event_batches : numpy.ndarray
        int64, one entry per membership event.
    event_entered : numpy.ndarray
        bool, True for an entering event, False for a leaving one.
    """

    ids: np.ndarray
    parents: np.ndarray
    births: np.ndarray
    batches: np.ndarray
    fitness: np.ndarray
    descriptors: np.ndarray
    status: np.ndarray
    operators: np.ndarray
    errors: np.ndarray
    genomes: np.ndarray
    event_ids: np.ndarray
    event_evaluations: np.ndarray
    event_batches: np.ndarray
    event_entered: np.ndarray


class LineageStore:
    """An SQLite lineage file, for writing during a run and for queries afterwards.

    Parameters
    ----------
    path : str or Path
        The SQLite file. Created (with its schema) if missing.
    descriptor_names : sequence of str, optional
        Required when creating a new store.
    readonly : bool
        Open an existing store for queries only (no materialisation either).
    """

    def __init__(
        self,
        path: str | Path,
        descriptor_names: Sequence[str] | None = None,
        readonly: bool = False,
    ) -> None:
        self.path = Path(path)
        self._readonly = readonly
        self._closed = False
        self._cache: tuple[int, Columns] | None = None
        self._membership: str | None = None
        exists = self.path.exists() and self.path.stat().st_size > 0
        if readonly and not exists:
            raise LineageError(f"no lineage store at {self.path}")
        self._checksums = True  # whether ``batches`` has a checksum column
        try:
            self._db = self._connect()
            if exists:
                meta = self._read_meta()
                names = meta.get("descriptor_names")
                if names is None:
                    raise LineageError(f"{self.path} is not a qdmod lineage store")
                self.descriptor_names = _names(json.loads(names))
                self._membership = json.loads(meta.get("membership", "null"))
                self._checksums = "checksum" in {
                    row[1] for row in self._db.execute("PRAGMA table_info(batches)")}
                if not self._checksums and not readonly:
                    self._add_checksums()
            else:
                if descriptor_names is None:
                    raise ValueError("descriptor_names are needed to create a lineage store")
                self.descriptor_names = list(descriptor_names)
                self._create()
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
        self._descriptor_columns = [f"descriptor_{j}" for j in range(len(self.descriptor_names))]

    def _close_quietly(self) -> None:
        """Closes the connection of a store that failed to open (if it got one)."""
        db = getattr(self, "_db", None)
        if db is not None:
            with contextlib.suppress(sqlite3.Error):
                db.close()
        self._closed = True

    def _add_checksums(self) -> None:
        """Adds the checksum column to a store of schema version 1 opened for writing."""
        with self._db:
            self._db.execute("ALTER TABLE batches ADD COLUMN checksum TEXT")
            self._db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)",
                             (json.dumps(SCHEMA_VERSION),))
            self._seal_meta()
        self._checksums = True

    @contextlib.contextmanager
    def _reading(self) -> Iterator[None]:
        """Turns SQLite's errors while reading into a LineageError naming the file."""
        try:
            yield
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

    def _connect(self) -> sqlite3.Connection:
        if self._readonly:
            return sqlite3.connect(f"file:{self.path.resolve()}?mode=ro", uri=True)
        db = sqlite3.connect(self.path)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=NORMAL")
        return db

    @property
    def _conn(self) -> sqlite3.Connection:
        if self._closed:  # queries after close() reopen the file
            self._closed = False
            self._db = self._connect()
        return self._db

    # -- schema --------------------------------------------------------------------

    def _create(self) -> None:
        d_cols = "".join(f", descriptor_{j} REAL" for j in range(len(self.descriptor_names)))
        with self._db:
            self._db.executescript(
                f"""
                CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT);
                CREATE TABLE batches (
                    batch INTEGER PRIMARY KEY, evaluation INTEGER, size INTEGER,
                    ids BLOB, parents BLOB, births BLOB, fitness BLOB, descriptors BLOB,
                    status BLOB, operators TEXT, errors TEXT, genomes TEXT,
                    entered BLOB, left BLOB, checksum TEXT);
                CREATE TABLE individuals (
                    id INTEGER PRIMARY KEY, parent_0 INTEGER, parent_1 INTEGER,
                    operator TEXT, birth INTEGER, batch INTEGER, fitness REAL{d_cols},
                    status TEXT, error TEXT, genome TEXT);
                CREATE TABLE events (
                    evaluation INTEGER, batch INTEGER, id INTEGER, event TEXT);
                CREATE INDEX individuals_by_parent_0 ON individuals (parent_0);
                CREATE INDEX events_by_id ON events (id);
                """
            )
            self._db.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [("schema_version", json.dumps(SCHEMA_VERSION)),
                 ("descriptor_names", json.dumps(self.descriptor_names)),
                 ("materialized_batches", "0")],
            )
            self._seal_meta()

    def _seal_meta(self) -> None:
        """Stores the checksum of the ``meta`` table (inside the caller's transaction)."""
        entries = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                         (META_CHECKSUM, json.dumps(meta_checksum(entries))))

    def _read_meta(self) -> dict[str, str]:
        try:
            entries = dict(self._conn.execute("SELECT key, value FROM meta").fetchall())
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
        return {key: json.loads(value) for key, value in self._read_meta().items()}

    def set_meta(self, **values: Any) -> None:
        """Stores JSON-serialisable values in the ``meta`` table."""
        self._check_writable()
        if META_CHECKSUM in values:
            raise ValueError(f"{META_CHECKSUM!r} is the store's own meta entry")
        with self._writing("write to"), self._conn:
            self._db.executemany(
                "INSERT OR REPLACE INTO meta VALUES (?, ?)",
                [(k, json.dumps(v, default=str)) for k, v in values.items()],
            )
            self._seal_meta()

    def _check_writable(self) -> None:
        if self._readonly:
            raise LineageError(f"lineage store {self.path} is not open for writing")

    # -- writing -------------------------------------------------------------------

    def write_batch(
        self,
        batch: Individuals,
        batch_index: int,
        evaluation: int,
        entered: np.ndarray,
        left: np.ndarray,
        membership: str = "archive",
        genomes: Sequence[str] | None = None,
    ) -> str:
        """Records an evaluated batch and the membership changes it caused, atomically.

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

        Returns
        -------
        str
            The batch's checksum (:func:`row_checksum`).
        """
        self._check_writable()
        if membership not in EVENTS:
            raise ValueError(f"membership must be one of {sorted(EVENTS)}, got {membership!r}")
        # an evaluated batch has every column
        assert batch.ids is not None and batch.births is not None
        assert batch.fitness is not None and batch.descriptors is not None
        assert batch.status is not None and batch.errors is not None
        errors = {
            str(i): str(batch.errors[i])
            for i in np.flatnonzero(batch.status != "ok").tolist()
            if batch.errors[i] is not None
        }
        codes, vocabulary = pd.factorize(batch.operators)
        status = np.zeros(len(batch), dtype=np.int8)
        for name, code in _STATUS_INDEX.items():
            status[batch.status == name] = code
        row = (
            int(batch_index), int(evaluation), len(batch),
            _pack(batch.ids, np.int64), _pack(batch.parents, np.int64),
            _pack(batch.births, np.int64), _pack(batch.fitness, np.float64),
            _pack(batch.descriptors, np.float64), status.tobytes(),
            json.dumps([list(vocabulary), _pack(codes, np.int64).hex()]), json.dumps(errors),
            None if genomes is None else json.dumps(list(genomes)),
            _pack(entered, np.int64), _pack(left, np.int64),
        )
        try:
            with self._conn:
                if membership != self._membership:
                    self._db.execute("INSERT OR REPLACE INTO meta VALUES ('membership', ?)",
                                     (json.dumps(membership),))
                    self._seal_meta()
                    self._membership = membership
                before = self._db.execute("SELECT checksum FROM batches WHERE batch = ?",
                                          (int(batch_index) - 1,)).fetchone()
                checksum = row_checksum(None if before is None else before[0], row)
                self._db.execute(
                    f"INSERT INTO batches ({', '.join(_BATCH_COLUMNS)}, checksum) "
                    f"VALUES ({', '.join('?' * (len(_BATCH_COLUMNS) + 1))})",
                    (*row, checksum),
                )
        except sqlite3.Error as exc:  # disk full, read-only or vanished file ...
            self._membership = None  # re-read: the transaction was rolled back
            raise LineageError(
                f"could not write batch {batch_index} to lineage store {self.path}: "
                f"{one_line(exc)} (is the disk full or the directory read-only?); the "
                "batches before it are intact") from exc
        return checksum

    def materialize(self) -> int:
        """Unpacks every batch not yet unpacked into ``individuals`` and ``events``.

        Idempotent and incremental (a resumed run's new batches are added); one
        transaction. Returns the number of individuals added.
        """
        self._check_writable()
        done = int(json.loads(self._read_meta()["materialized_batches"]))
        total = self._batch_count()
        if done >= total:
            return 0
        columns = self._columns(first_batch=done)
        enter, leave = EVENTS[self.meta.get("membership", "archive")]
        rows = [
            (i, None if p0 == NO_PARENT else p0, None if p1 == NO_PARENT else p1, op, b, bt,
             None if f != f else f, *(None if v != v else v for v in d), s, e, g)
            for i, (p0, p1), op, b, bt, f, d, s, e, g in zip(
                columns.ids.tolist(), columns.parents.tolist(), columns.operators.tolist(),
                columns.births.tolist(), columns.batches.tolist(), columns.fitness.tolist(),
                columns.descriptors.tolist(), columns.status.tolist(),
                columns.errors.tolist(), columns.genomes.tolist(), strict=True,
            )
        ]
        events = [
            (ev, bt, i, enter if entered else leave)
            for ev, bt, i, entered in zip(
                columns.event_evaluations.tolist(), columns.event_batches.tolist(),
                columns.event_ids.tolist(), columns.event_entered.tolist(), strict=True,
            )
        ]
        names = ["id", "parent_0", "parent_1", "operator", "birth", "batch", "fitness",
                 *self._descriptor_columns, "status", "error", "genome"]
        with self._writing("materialise"), self._conn:
            self._db.executemany(
                f"INSERT INTO individuals ({', '.join(names)}) "
                f"VALUES ({', '.join('?' * len(names))})",
                rows,
            )
            self._db.executemany("INSERT INTO events VALUES (?, ?, ?, ?)", events)
            self._db.execute("UPDATE meta SET value = ? WHERE key = 'materialized_batches'",
                             (json.dumps(total),))
            self._seal_meta()
        return len(rows)

    def truncate(self, batches: int) -> int:
        """Forgets every batch from index ``batches`` on (a resumed run rewrites them).

        Returns the number of batches removed. Materialised rows of those batches are
        removed too, in the same transaction.
        """
        batches = check_int("batches", batches, 0)
        self._check_writable()
        done = int(json.loads(self._read_meta()["materialized_batches"]))
        with self._writing("drop the batches after the checkpoint from"), self._conn:
            removed = self._db.execute("DELETE FROM batches WHERE batch >= ?",
                                       (int(batches),)).rowcount
            self._db.execute("DELETE FROM individuals WHERE batch >= ?", (int(batches),))
            self._db.execute("DELETE FROM events WHERE batch >= ?", (int(batches),))
            self._db.execute("UPDATE meta SET value = ? WHERE key = 'materialized_batches'",
                             (json.dumps(min(done, int(batches))),))
            self._seal_meta()
        self._cache = None
        return removed

    def copy_to(self, path: str | Path) -> None:
        """A consistent copy of the store at ``path`` (SQLite's online backup).

        Works on an open or a closed store: it reads the file through a new connection.
        """
        source = sqlite3.connect(self.path)
        target = sqlite3.connect(Path(path))
        try:
            with target:
                source.backup(target)
        finally:
            target.close()
            source.close()

    def close(self) -> None:
        """Closes the connection (checkpointing the WAL into the main file).

        Queries (and writes, for a store opened writable) still work afterwards: they
        reopen the file.
        """
        if not self._closed:
            self._db.close()
        self._closed = True

    def __enter__(self) -> LineageStore:
        """The store, closed on leaving a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Closes the store (:meth:`close`) on leaving a ``with`` block."""
        self.close()

    # -- reading -------------------------------------------------------------------

    def _batch_count(self) -> int:
        with self._reading():
            return int(self._conn.execute("SELECT COUNT(*) FROM batches").fetchone()[0])

    @property
    def batches(self) -> int:
        """The number of batches recorded."""
        return self._batch_count()

    def batch_checksum(self, batch: int) -> str | None:
        """The stored checksum of batch ``batch`` (None: no such batch, or none stored)."""
        batch = check_int("batch", batch, 0)
        if not self._checksums:
            return None
        with self._reading():
            row = self._conn.execute("SELECT checksum FROM batches WHERE batch = ?",
                                     (batch,)).fetchone()
        return None if row is None else row[0]

    def _checked_rows(self, first_batch: int = 0,
                      batches: int | None = None) -> Iterator[tuple[Any, ...]]:
        """The stored rows of the batches from ``first_batch`` on, each checked.

        Stops before batch ``batches`` if given. A batch whose checksum does not match
        (or that is missing from the sequence) is a :class:`LineageError` naming the
        file and the batch; batches stored without a checksum are not checked.
        """
        checked = self._checksums
        previous = self.batch_checksum(first_batch - 1) if first_batch > 0 else None
        columns = ", ".join((*_BATCH_COLUMNS, "checksum")) if checked else \
            ", ".join(_BATCH_COLUMNS)
        expected = first_batch
        upto = "" if batches is None else f" AND batch < {int(batches)}"
        with self._reading():
            cursor = self._conn.execute(
                f"SELECT {columns} FROM batches WHERE batch >= ?{upto} ORDER BY batch",
                (first_batch,))
            for stored in cursor:
                row, checksum = (stored[:-1], stored[-1]) if checked else (stored, None)
                if row[0] != expected:
                    raise LineageError(
                        f"batch {expected} of lineage store {self.path} is missing (the next "
                        f"is {row[0]}): the file was changed after the run wrote it; "
                        f"{_ADVICE}")
                if checksum is not None and checksum != row_checksum(previous, row):
                    raise LineageError(
                        f"batch {expected} of lineage store {self.path} does not match its "
                        f"checksum: the file was changed after the run wrote it; {_ADVICE}")
                previous = checksum
                expected += 1
                yield row

    def verify(self, batches: int | None = None) -> int:
        """Checks the checksums of the stored batches (the first ``batches`` if given).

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
        count = sum(1 for _ in self._checked_rows(0, batches))
        if batches is not None and count < batches:
            raise LineageError(f"lineage store {self.path} holds {count} batches, not the "
                               f"{batches} expected: batches were removed after the run "
                               f"wrote them; {_ADVICE}")
        return count

    def _columns(self, first_batch: int = 0) -> Columns:
        """All recorded batches from ``first_batch`` on, unpacked (cached for reads).

        Every batch is checked against its checksum as it is read (:meth:`verify`).
        """
        count = self._batch_count()
        if first_batch == 0 and self._cache is not None and self._cache[0] == count:
            return self._cache[1]
        d = len(self.descriptor_names)
        parts: dict[str, list[Any]] = {name: [] for name in Columns.__dataclass_fields__}
        for row in self._checked_rows(first_batch):
            try:
                self._unpack_row(row, d, parts)
            except (ValueError, TypeError, KeyError, IndexError) as exc:
                raise LineageError(f"batch {row[0]} of lineage store {self.path} is "
                                   f"malformed ({type(exc).__name__}: {one_line(exc)}); "
                                   f"{_ADVICE}") from None
        empty = {
            "parents": np.empty((0, 2), np.int64), "descriptors": np.empty((0, d)),
            "fitness": np.empty(0), "event_entered": np.empty(0, bool),
            "status": np.empty(0, object), "operators": np.empty(0, object),
            "errors": np.empty(0, object), "genomes": np.empty(0, object),
        }
        columns = Columns(**{
            name: np.concatenate(values) if values else empty.get(name, np.empty(0, np.int64))
            for name, values in parts.items()
        })
        if first_batch == 0:
            self._cache = (count, columns)
        return columns

    @staticmethod
    def _unpack_row(row: tuple[Any, ...], d: int, parts: dict[str, list[Any]]) -> None:
        """Appends the columns of one stored batch row to ``parts``."""
        (b, evaluation, size, ids, parents, births, fitness, descriptors, status,
         operators, errors, genomes, entered, left) = row
        parts["ids"].append(_unpack(ids, np.int64))
        parts["parents"].append(_unpack(parents, np.int64).reshape(size, 2))
        parts["births"].append(_unpack(births, np.int64))
        parts["batches"].append(np.full(size, b, dtype=np.int64))
        parts["fitness"].append(_unpack(fitness, np.float64))
        parts["descriptors"].append(_unpack(descriptors, np.float64).reshape(size, d))
        codes = np.frombuffer(status, dtype=np.int8)
        parts["status"].append(np.array(STATUS_CODES, dtype=object)[codes])
        vocabulary, codes = json.loads(operators)
        parts["operators"].append(
            np.array(vocabulary, dtype=object)[_unpack(bytes.fromhex(codes), np.int64)]
        )
        error_column = np.full(size, None, dtype=object)
        for index, text in json.loads(errors).items():
            error_column[int(index)] = text
        parts["errors"].append(error_column)
        genome_column = np.full(size, None, dtype=object)
        if genomes is not None:
            genome_column[:] = json.loads(genomes)
        parts["genomes"].append(genome_column)
        came, went = _unpack(entered, np.int64), _unpack(left, np.int64)
        parts["event_ids"].append(np.concatenate([came, went]))
        parts["event_evaluations"].append(np.full(len(came) + len(went), evaluation))
        parts["event_batches"].append(np.full(len(came) + len(went), b))
        parts["event_entered"].append(
            np.concatenate([np.ones(len(came), bool), np.zeros(len(went), bool)])
        )

    def _frame(self, rows: np.ndarray | slice, columns: Columns, genomes: bool) -> pd.DataFrame:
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

    def columns(self) -> Columns:
        """Every recorded individual and event as arrays (the fast path for analysis)."""
        return self._columns()

    def individuals(self, genomes: bool = False) -> pd.DataFrame:
        """Every recorded individual, by id: one row each, parents -1 where none."""
        columns = self._columns()
        order = np.argsort(columns.ids, kind="stable")
        return self._frame(order, columns, genomes)

    def individual(self, id_: int, genomes: bool = True) -> pd.Series:
        """One individual's row; ``KeyError`` if it was never recorded.

        ``TypeError`` if ``id_`` is not an integer.
        """
        id_ = check_int("id_", id_)
        columns = self._columns()
        rows = np.flatnonzero(columns.ids == id_)
        if not len(rows):
            raise KeyError(f"individual {id_} is not in {self.path}")
        return self._frame(rows, columns, genomes).iloc[0]

    def events(self) -> pd.DataFrame:
        """Every membership event, batch by batch (entering before leaving)."""
        columns = self._columns()
        enter, leave = EVENTS[self.meta.get("membership", "archive")]
        return pd.DataFrame({
            "evaluation": columns.event_evaluations,
            "batch": columns.event_batches,
            "id": columns.event_ids,
            "event": np.where(columns.event_entered, enter, leave),
        })

    def population_at(self, evaluation: int, genomes: bool = False) -> pd.DataFrame:
        """The population (or archive) once ``evaluation`` evaluations were done.

        Members that entered at or before ``evaluation`` and had not left by then, by
        id, with the column ``entered`` (evaluation count when the member entered).
        """
        evaluation = check_int("evaluation", evaluation)
        columns = self._columns()
        upto = columns.event_evaluations <= evaluation
        ids = columns.event_ids[upto]
        came = columns.event_entered[upto]
        entered_at = dict(zip(ids[came].tolist(), columns.event_evaluations[upto][came].tolist(),
                              strict=True))
        members = np.setdiff1d(ids[came], ids[~came])
        rows = np.flatnonzero(np.isin(columns.ids, members))
        rows = rows[np.argsort(columns.ids[rows], kind="stable")]
        frame = self._frame(rows, columns, genomes)
        frame["entered"] = [entered_at[i] for i in frame["id"].tolist()]
        return frame

    @property
    def evaluations(self) -> int:
        """Evaluations recorded (that of the last batch; 0 when empty)."""
        with self._reading():
            value = self._conn.execute("SELECT MAX(evaluation) FROM batches").fetchone()[0]
        return 0 if value is None else int(value)

    def final_population(self, genomes: bool = False) -> pd.DataFrame:
        """The population after the last recorded batch."""
        return self.population_at(self.evaluations, genomes=genomes)

    def ancestry(self, id_: int, genomes: bool = False) -> pd.DataFrame:
        """The individual and all its ancestors (through both parents), with their depth.

        A recursive SQL query on the materialised ``individuals`` table (materialised
        first if needed; a read-only store must have been materialised). ``depth`` is
        the number of generations back along the shortest path (0 for the individual
        itself). Shared ancestors appear once. Parents are -1 where there is none.
        """
        id_ = check_int("id_", id_)
        self.individual(id_, genomes=False)  # KeyError if unknown
        if not self._readonly:
            self.materialize()
        elif int(json.loads(self._read_meta()["materialized_batches"])) < self._batch_count():
            raise LineageError(
                f"{self.path} is open read-only and not materialised; open it writable"
            )
        columns = ", ".join(
            ["i.id", "i.parent_0", "i.parent_1", "i.operator", "i.birth", "i.batch",
             "i.fitness", *(f"i.{c}" for c in self._descriptor_columns), "i.status",
             "i.error", *(["i.genome"] if genomes else [])]
        )
        sql = f"""
            WITH RECURSIVE ancestors(id, depth) AS (
                SELECT ?, 0
                UNION
                SELECT p.parent, a.depth + 1
                FROM ancestors a
                JOIN (SELECT id, parent_0 AS parent FROM individuals WHERE parent_0 IS NOT NULL
                      UNION ALL
                      SELECT id, parent_1 FROM individuals WHERE parent_1 IS NOT NULL) p
                  ON p.id = a.id
            )
            SELECT {columns}, MIN(a.depth) AS depth
            FROM ancestors a JOIN individuals i ON i.id = a.id
            GROUP BY i.id ORDER BY depth, i.id
        """
        with self._reading():
            frame = pd.read_sql_query(sql, self._conn, params=(int(id_),))
        frame = frame.rename(columns=dict(zip(self._descriptor_columns, self.descriptor_names,
                                              strict=True)))
        for column in ("parent_0", "parent_1"):
            frame[column] = frame[column].fillna(NO_PARENT).astype(np.int64)
        return frame

    def __len__(self) -> int:
        """The number of individuals recorded, over all batches."""
        with self._reading():
            value = self._conn.execute("SELECT SUM(size) FROM batches").fetchone()[0]
        return 0 if value is None else int(value)

    def __repr__(self) -> str:
        """The store as ``LineageStore('path')``."""
        return f"LineageStore({str(self.path)!r})"
