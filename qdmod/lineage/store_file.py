"""Opening a lineage store's file: created, or checked and migrated, and its connection.

:class:`StoreFile` is the part of a :class:`~qdmod.lineage.LineageStore` that holds
the SQLite connection: it creates a new file with its tables
(:mod:`qdmod.lineage.schema`), or opens an existing one, checks its ``meta`` table
against the checksum sealed into it (:data:`META_CHECKSUM`) and migrates an older
schema (in place when writable, in memory when read-only; see the store's docstring).
It reopens the file for a query after :meth:`StoreFile.close`, and runs the store's
transactions under the lock that the store's writer thread takes too.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import sqlite3
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from qdmod.errors import LineageError, one_line
from qdmod.lineage.legacy import _LegacyBatchError, migrate
from qdmod.lineage.schema import (
    NUMBERED_DESCRIPTORS_SCHEMA,
    SCHEMA_VERSION,
    check_descriptor_names,
    create_meta,
    create_tables,
    numbered_columns,
    rename_descriptor_columns,
)
from qdmod.lineage.stored_rows import wal_mode

#: The ``meta`` key of the checksum over the other ``meta`` entries.
META_CHECKSUM = "meta_sha256"
#: What to do about a damaged store: the end of every such message.
ADVICE = "restore it from a copy, or re-run the run"


def meta_checksum(entries: dict[str, str]) -> str:
    """The SHA-256 of the ``meta`` entries (key -> stored text), but ``meta_sha256``."""
    body = {k: v for k, v in entries.items() if k != META_CHECKSUM}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def has_info_table(db: sqlite3.Connection) -> bool:
    """Whether the store has the optional ``evaluation_info`` table (see its schema)."""
    return db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND "
                      "name = 'evaluation_info'").fetchone() is not None


def _names(value: Any) -> list[str]:
    """The ``descriptor_names`` meta entry, checked: a list of str."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"descriptor_names must be a list of str, got {value!r}")
    return value


class StoreFile:
    """A lineage store's SQLite file, opened (or created) and checked.

    Parameters
    ----------
    path : Path
        The SQLite file. Created (with its schema) if missing or empty.
    descriptor_names : sequence of str, optional
        Required when creating the file (checked before it is made).
    readonly : bool
        Open an existing file for queries only (``LineageError`` if there is none).

    Attributes
    ----------
    db : sqlite3.Connection
        The connection, in autocommit mode (:attr:`conn` reopens a closed file).
    descriptor_names : list of str
        The descriptor names, as the ``meta`` table holds them.
    descriptor_columns : list of str
        The ``individuals`` table's descriptor columns as the file names them: the
        descriptor names (schema 4), ``descriptor_0`` ... (a schema-3 file read-only).
    membership : str or None
        The ``membership`` meta entry (None until a batch was written).
    lock : threading.RLock
        Held by every transaction and read, and by the writer thread's writes.
    closed : bool
        Whether :meth:`close` closed the connection (:attr:`conn` reopens it).

    Raises
    ------
    LineageError
        If the file cannot be opened, is not a lineage store, is damaged or is of a
        newer schema.
    ValueError
        If a new file's descriptor names are missing or not valid.
    """

    db: sqlite3.Connection

    def __init__(self, path: Path, descriptor_names: Sequence[str] | None,
                 readonly: bool) -> None:
        self.path = path
        self.readonly = readonly
        self.closed = False
        self.membership: str | None = None
        self.lock = threading.RLock()
        self.descriptor_names: list[str] = []
        self.descriptor_columns: list[str] = []
        exists = self.path.exists() and self.path.stat().st_size > 0
        if readonly and not exists:
            raise LineageError(f"no lineage store at {self.path}")
        if not exists and descriptor_names is not None:  # before the file is made
            descriptor_names = check_descriptor_names(descriptor_names)
        try:
            if exists:
                self.db = self._open_existing()
            else:
                if descriptor_names is None:
                    raise ValueError("descriptor_names are needed to create a lineage store")
                self.descriptor_names = list(descriptor_names)
                self.descriptor_columns = list(self.descriptor_names)
                self.db = self._connect()
                with self.transaction():
                    create_meta(self.db, self.descriptor_names)
                    create_tables(self.db, self.descriptor_names)
                    self.seal_meta()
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
                               f"table is malformed ({one_line(exc)}); {ADVICE}") from None
        except LineageError:
            self._close_quietly()
            raise

    # -- connecting and migrating ------------------------------------------------------

    def _connect(self) -> sqlite3.Connection:
        """A connection in autocommit mode (transactions are explicit)."""
        if self.readonly:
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
        db = self.db = self._connect()
        meta = self.read_meta()
        names = meta.get("descriptor_names")
        if names is None:
            raise LineageError(f"{self.path} is not a qdmod lineage store")
        self.descriptor_names = _names(json.loads(names))
        self.membership = json.loads(meta.get("membership", "null"))
        version = json.loads(meta.get("schema_version", "1"))
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise LineageError(f"{self.path} has lineage schema version {version!r}; this "
                               f"qdmod reads versions up to {SCHEMA_VERSION}: upgrade qdmod")
        self.descriptor_columns = list(self.descriptor_names)
        if version == NUMBERED_DESCRIPTORS_SCHEMA:
            if self.readonly:  # read under the old column names, the file left as it is
                self.descriptor_columns = numbered_columns(len(self.descriptor_names))
            else:
                self._rename_descriptor_columns()
        elif version < SCHEMA_VERSION:
            if self.readonly:  # read a migrated copy, leave the file as it is
                memory = sqlite3.connect(":memory:", isolation_level=None,
                                         check_same_thread=False)
                db.backup(memory)
                db.close()
                db = self.db = memory
            self._migrate()
        return db

    def _migrate(self) -> None:
        """Rewrites a store of schema 1 or 2 as schema 3 (in the current connection)."""
        try:
            migrate(self.db, self.descriptor_names, self.membership or "archive")
        except _LegacyBatchError as exc:
            raise LineageError(f"batch {exc.batch} of lineage store {self.path} {exc.problem}"
                               f": the file was changed after the run wrote it; "
                               f"{ADVICE}") from None
        self.seal_meta()
        self.db.execute("COMMIT")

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
        with self.writing("migrate"), self.transaction() as db:
            rename_descriptor_columns(db, names)
            db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)",
                       (json.dumps(SCHEMA_VERSION),))
            self.seal_meta()

    def _close_quietly(self) -> None:
        """Closes the connection of a file that failed to open (if it got one)."""
        db = getattr(self, "db", None)
        if db is not None:
            with contextlib.suppress(sqlite3.Error):
                db.close()
        self.closed = True

    # -- using the connection ----------------------------------------------------------

    @property
    def conn(self) -> sqlite3.Connection:
        """The connection; after :meth:`close`, the file reopened (and checked again)."""
        if self.closed:  # queries after close() reopen the file, checked again
            try:
                self.db = self._open_existing()
            except BaseException:  # refused: stays closed, so the next query checks again
                self._close_quietly()
                raise
            self.closed = False
        return self.db

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One transaction on the connection: committed, or rolled back."""
        with self.lock:
            db = self.conn
            db.execute("BEGIN IMMEDIATE")
            try:
                yield db
            except BaseException:
                with contextlib.suppress(sqlite3.Error):
                    db.execute("ROLLBACK")
                raise
            db.execute("COMMIT")

    @contextlib.contextmanager
    def writing(self, what: str) -> Iterator[None]:
        """Turns SQLite's errors while writing into a LineageError naming the file."""
        try:
            yield
        except sqlite3.Error as exc:  # disk full, read-only or vanished file ...
            raise LineageError(
                f"could not {what} lineage store {self.path}: {one_line(exc)} (is the disk "
                "full or the directory read-only?); it is left as it was") from None

    def check_writable(self) -> None:
        """Raises ``LineageError`` if the file was opened read-only."""
        if self.readonly:
            raise LineageError(f"lineage store {self.path} is not open for writing")

    def close(self) -> None:
        """Closes the connection, a plain rollback-journal file again when writable."""
        if not self.readonly:
            with contextlib.suppress(sqlite3.Error):  # a reader has it open: stays WAL
                self.db.execute("PRAGMA journal_mode=DELETE")
        with contextlib.suppress(sqlite3.Error):
            self.db.close()
        self.closed = True

    def drop_batches(self, batches: int) -> int:
        """Deletes every batch from ``batches`` on, with its rows; how many, in one transaction."""
        with self.writing("drop the batches after the checkpoint from"), \
                self.transaction() as db:
            removed = db.execute("DELETE FROM batches WHERE batch >= ?", (batches,)).rowcount
            db.execute("DELETE FROM genomes WHERE id IN (SELECT id FROM individuals WHERE "
                       "batch >= ?)", (batches,))
            if has_info_table(db):
                db.execute("DELETE FROM evaluation_info WHERE id IN (SELECT id FROM "
                           "individuals WHERE batch >= ?)", (batches,))
            db.execute("DELETE FROM individuals WHERE batch >= ?", (batches,))
            db.execute("DELETE FROM events WHERE batch >= ?", (batches,))
        return int(removed)

    # -- meta --------------------------------------------------------------------------

    def seal_meta(self) -> None:
        """Stores the checksum of the ``meta`` table (inside the caller's transaction)."""
        entries = dict(self.db.execute("SELECT key, value FROM meta").fetchall())
        self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                        (META_CHECKSUM, json.dumps(meta_checksum(entries))))

    def write_meta(self, values: dict[str, Any]) -> None:
        """Stores JSON-serialisable values in the ``meta`` table, sealed, in one transaction."""
        with self.writing("write to"), self.transaction() as db:
            db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                           [(k, json.dumps(v, default=str)) for k, v in values.items()])
            self.seal_meta()
        if "membership" in values:
            self.membership = values["membership"]

    def read_meta(self) -> dict[str, str]:
        """The ``meta`` entries as stored (JSON texts), checked against their checksum."""
        try:
            entries = dict(self.db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.DatabaseError as exc:
            raise LineageError(f"{self.path} is not a readable qdmod lineage store: "
                               f"{one_line(exc)}") from None
        sealed = entries.get(META_CHECKSUM)
        if sealed is not None and sealed != json.dumps(meta_checksum(entries)):
            raise LineageError(f"the meta table of lineage store {self.path} does not match "
                               f"its checksum: the file was changed after the run wrote it; "
                               f"{ADVICE}")
        return {k: v for k, v in entries.items() if k != META_CHECKSUM}
