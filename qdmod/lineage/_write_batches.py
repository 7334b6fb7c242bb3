"""Writes planned batches into a lineage store, in the optimiser's process or in a child.

A *plan* (:meth:`qdmod.lineage.batch_rows.BatchRows.plan`) is a batch ready for SQL:
its statements, the columns they bind (NumPy arrays, converted to SQL values here) and
the ``batches`` row with its checksum. :func:`write_plans` writes them in one
transaction.

Run as a script (``python _write_batches.py STORE PARENT_PID``), this file is the
lineage writer process: it reads pickled messages from its standard input, written by
:class:`qdmod.lineage.writer_process.ProcessWriter` in the optimiser's process (its
parent, which made every byte of them; nothing else is ever unpickled), and writes the
batches with a connection of its own, so that ordering, normalising and planning a
batch, SQLite's work and the GIL it needs between rows are all on another core. It
imports the standard library, NumPy and the few modules of ``qdmod.lineage`` that import
nothing else (:func:`_batch_rows_module`; qdmod's own import takes seconds), and it
stops, without writing what is left, when its parent is gone.

Once it has its connection it says ``("ready",)`` on its standard output. Messages,
each pickled and :func:`framed`: ``("batch", columns)``
(:func:`qdmod.lineage.batch_rows.batch_columns`, as
:func:`packed` sends them); ``("flush",)``, answered with
``("ok",)`` or ``("error", message)`` on its standard output once every batch before it
is written (or one failed: then no later batch is written); ``("close",)``. Batches
that are already waiting when it reads one are written with it in one transaction (up
to :data:`GROUP_BATCHES`): a cheap run's batches come faster than SQLite commits them
one by one.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import select
import signal
import sqlite3
import struct
import sys
import time
from itertools import repeat
from typing import Any

import numpy as np

#: A missing parent's id (:data:`qdmod.individuals.NO_PARENT`).
NO_PARENT = -1
_INT = np.dtype("<i8")
_FLOAT = np.dtype("<f8")
#: The end of the message of a batch that could not be written.
ADVICE = "(is the disk full or the directory read-only?); the batches before it are intact"


def sql_values(kind: str, values: Any) -> list[Any]:
    """A planned column as SQL values.

    ``kind`` is "int" (int64 array), "parent" (int64, -1 for none: NULL), "float"
    (float64, NaN: NULL) or "list" (values as they are).
    """
    if kind == "list":
        return list(values)
    listed: list[Any] = values.tolist()
    if kind == "parent" and (values == NO_PARENT).any():
        return [None if v == NO_PARENT else v for v in listed]
    if kind == "float" and np.isnan(values).any():
        return [None if v != v else v for v in listed]
    return listed


def packed(columns: dict[str, Any]) -> dict[str, Any]:
    """``columns`` as sent to the child: arrays as bytes, one-valued ones as the value.

    :func:`unpacked` undoes it.

    Pickling an array costs about 2 microseconds whatever its size, a column of 540
    operator names 9; as bytes and one name, a sphere batch pickles in a fifth of
    the time.
    """
    out: dict[str, Any] = {}
    for name, value in columns.items():
        if isinstance(value, np.ndarray):
            if value.dtype != object:
                value = ("array", value.dtype.str, value.shape, value.tobytes())
            elif len(value) and _one_value(value):
                value = ("filled", value[0], len(value))
        out[name] = value
    return out


def _one_value(values: np.ndarray) -> bool:
    """Whether an object array holds one value throughout (False for unhashable ones)."""
    try:
        return len(set(values.tolist())) == 1
    except TypeError:
        return False


def unpacked(columns: dict[str, Any]) -> dict[str, Any]:
    """A batch's columns as arrays again, from what :func:`packed` sent.

    The numeric arrays are read-only views of the bytes received.
    """
    out: dict[str, Any] = {}
    for name, value in columns.items():
        if isinstance(value, tuple) and value[0] == "array":
            _, dtype, shape, data = value
            value = np.frombuffer(data, dtype=np.dtype(dtype)).reshape(shape)
        elif isinstance(value, tuple) and value[0] == "filled":
            _, one, count = value
            value = np.empty(count, dtype=object)
            value.fill(one)
        out[name] = value
    return out


def text_column_bytes(rows: int, values: list[Any] | None, distinct: set[Any]) -> bytes:
    """A text column of ``rows`` rows (str or None each) as checksum bytes.

    ``distinct`` is the set of its values, and ``values`` the column itself (None when
    it has one value: then the bytes are that value and the count).
    """
    if len(distinct) == 1:  # the common case: one operator, status, error for the batch
        return json.dumps([rows, next(iter(distinct))]).encode()
    assert values is not None
    return json.dumps(values).encode()


def batch_checksum(previous: str | None, of: dict[str, Any]) -> str:
    """A batch's checksum: SHA-256 of its rows, chained to the batch before.

    ``of`` holds the batch as :class:`qdmod.lineage.batch_rows.BatchRows` normalises
    it: ``batch``, ``evaluation``, the int64 arrays ``ids``, ``parents`` (n, 2),
    ``births``, ``entered``, ``left``, the float64 arrays ``fitness`` and
    ``descriptors`` (n, d), the text columns ``status``, ``operators`` and ``errors``
    as lists (None for one with a single value; ``distinct``: the set of each one's
    values, by name), ``genomes_sha256`` and ``info_sha256`` (None, or absent, for a
    batch without info: its checksum is then what it was before info existed).
    """
    descriptors = of["descriptors"]
    n, d = descriptors.shape
    digest = hashlib.sha256(b"qdmod.lineage.batch.3\0")
    digest.update((previous or "").encode() + b"\0")
    digest.update(np.array([of["batch"], of["evaluation"], n, d, len(of["entered"]),
                            len(of["left"])], dtype=_INT).tobytes())
    for name in ("ids", "parents", "births", "entered", "left"):
        digest.update(np.ascontiguousarray(of[name], dtype=_INT).tobytes())
    for name in ("fitness", "descriptors"):
        digest.update(np.ascontiguousarray(of[name], dtype=_FLOAT).tobytes())
    for name in ("status", "operators", "errors"):
        digest.update(text_column_bytes(n, of[name], of["distinct"][name]))
    digest.update((of["genomes_sha256"] or "").encode())
    info_sha256 = of.get("info_sha256")
    if info_sha256 is not None:
        digest.update(b"\0info\0" + info_sha256.encode())
    return digest.hexdigest()


def apply_plan(db: sqlite3.Connection | sqlite3.Cursor, plan: dict[str, Any]) -> str:
    """Executes one planned batch's statements (inside the caller's transaction).

    Returns the batch's checksum, computed here from the plan's ``checksum_of`` and the
    checksum of the batch before as the store holds it (the last value of the
    ``batches`` row).
    """
    of = plan["checksum_of"]
    before = db.execute("SELECT checksum FROM batches WHERE batch = ?",
                        (of["batch"] - 1,)).fetchone() if of["batch"] else None
    checksum = batch_checksum(None if before is None else before[0], of)
    row = (*plan["batch_row"][:-1], checksum)
    for statement in plan.get("setup", ()):
        db.execute(statement)
    for statement, columns, count in plan["inserts"]:
        if columns:
            rows: Any = zip(*(sql_values(kind, values) for kind, values in columns),
                            strict=True)
        else:
            rows = repeat((), count)
        db.executemany(statement, rows)
    db.execute(plan["batch_sql"], row)
    return str(row[-1])


def write_plans(db: sqlite3.Connection, plans: list[dict[str, Any]]) -> list[str]:
    """Writes planned batches, in order, in one transaction (rolled back if one fails).

    Returns their checksums (:func:`apply_plan`).
    """
    db.execute("BEGIN IMMEDIATE")
    try:
        checksums = [apply_plan(db, plan) for plan in plans]
    except BaseException:
        try:
            db.execute("ROLLBACK")
        except sqlite3.Error:
            pass
        raise
    db.execute("COMMIT")
    return checksums


def failure(batch: int, path: object, exc: sqlite3.Error) -> str:
    """The message of a batch that could not be written (on the thread or in the child)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"could not write batch {batch} to lineage store {path}: {text} {ADVICE}"


def connect(path: str) -> sqlite3.Connection:
    """The writer's connection: autocommit (transactions are explicit), WAL."""
    db = sqlite3.connect(path, isolation_level=None, timeout=60)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    return db


#: The length of a message, before its bytes on the pipe.
_LENGTH = struct.Struct("<Q")
#: Batches waiting in the pipe that the child writes in one transaction, at most.
GROUP_BATCHES = 64
#: The child looks for messages this often. It sleeps between looks rather than waiting
#: on the pipe: woken by every write, it would take the optimiser's core for a moment at
#: every batch (on the 100-D sphere, lineage added 14 % that way, 9 % this way).
POLL_SECONDS = 0.005


def framed(message: bytes) -> bytes:
    """``message`` as sent down the pipe: its length first (see :class:`_Messages`)."""
    return _LENGTH.pack(len(message)) + message


class _Messages:
    """The parent's messages, as they arrive on a file descriptor (:func:`framed`).

    Framed, so that the child can tell without waiting whether another whole message is
    already there (and write waiting batches in one transaction).
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._buffer = bytearray()
        self._start = 0
        self._back: list[tuple[Any, ...]] = []

    def next(self, wait: bool = True) -> tuple[Any, ...] | None:
        """The next message; None if ``wait`` is false and none has arrived whole.

        Raises
        ------
        EOFError
            If the parent closed the pipe (or is gone).
        """
        if self._back:
            return self._back.pop()
        while True:
            available = len(self._buffer) - self._start
            if available >= _LENGTH.size:
                (size,) = _LENGTH.unpack_from(self._buffer, self._start)
                end = self._start + _LENGTH.size + size
                if len(self._buffer) >= end:
                    message: tuple[Any, ...] = pickle.loads(
                        self._buffer[self._start + _LENGTH.size:end])
                    self._start = end
                    if self._start > len(self._buffer) // 2:
                        del self._buffer[:self._start]
                        self._start = 0
                    return message
            if not select.select([self._fd], [], [], 0)[0]:
                if not wait:
                    return None
                time.sleep(POLL_SECONDS)
                continue
            data = os.read(self._fd, 1 << 20)
            if not data:
                raise EOFError
            self._buffer += data

    def put_back(self, message: tuple[Any, ...]) -> None:
        """Makes ``message`` the next one again."""
        self._back.append(message)


def _reply(message: tuple[Any, ...]) -> None:
    sys.stdout.buffer.write(pickle.dumps(message))
    sys.stdout.buffer.flush()


def _die_with_parent() -> None:
    """Ends the process at once, as if killed with its parent: no close, no checkpoint.

    Closing the connection would fold the WAL into the store and remove ``-wal`` and
    ``-shm``: the folder of a killed run would go on changing after the kill.
    """
    os._exit(0)


def _killed_with_parent() -> None:
    """On Linux, asks the kernel to SIGKILL this process when its parent dies.

    So a killed run's writer stops with it, as a thread would, instead of finishing the
    batch it was writing after the kill. Elsewhere the checks of the parent suffice.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _batch_rows_module() -> Any:
    """:mod:`qdmod.lineage.batch_rows`, imported without running ``qdmod/__init__.py``.

    ``qdmod`` and ``qdmod.lineage`` are entered as bare packages over their folders, so
    that only ``batch_rows`` and what it imports (this file's functions, ``genomes``
    and ``schema``: the standard library and NumPy) are loaded: about 0.1 s, where
    ``import qdmod`` takes seconds and pulls in pyribs, pandas and PyBullet.
    """
    import types

    here = os.path.dirname(os.path.abspath(__file__))
    if sys.path and os.path.abspath(sys.path[0]) == here:
        sys.path.pop(0)  # the script's folder: its modules are imported as qdmod.lineage's
    for name, folder in (("qdmod", os.path.dirname(here)), ("qdmod.lineage", here)):
        if name not in sys.modules:
            package = types.ModuleType(name)
            package.__path__ = [folder]
            sys.modules[name] = package
    from qdmod.lineage import batch_rows

    return batch_rows


def main(path: str, parent: int) -> None:
    """The writer process: writes the batches its parent sends until told to close.

    ``parent`` is the pid of the process that started it. When that parent is gone
    (its standard input ends without "close", or the process has been handed to
    another parent) it stops at once, leaving the store as the kill left it but for the
    batch it was writing. A parent killed while this process was still starting (the
    batches it sent are still in the pipe) is caught by the pid: ``os.getppid()`` is
    then another process's.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _killed_with_parent()
    if os.getppid() != parent:  # the parent died before the line above took effect
        _die_with_parent()
    batch_rows = _batch_rows_module()
    db = connect(path)
    _reply(("ready",))
    error: str | None = None
    messages = _Messages(sys.stdin.fileno())
    while True:
        try:
            message = messages.next()
        except EOFError:  # the parent is gone
            _die_with_parent()
        assert message is not None
        kind = message[0]
        if kind == "batch":
            group = [message[1]]  # and the batches already waiting behind it
            while len(group) < GROUP_BATCHES and (waiting := messages.next(wait=False)):
                if waiting[0] != "batch":
                    messages.put_back(waiting)
                    break
                group.append(waiting[1])
            if os.getppid() != parent:  # orphaned: a resumed run may own the store
                _die_with_parent()
            if error is None:
                error = _write_group(db, [unpacked(columns) for columns in group],
                                     batch_rows, path)
        elif kind == "flush":
            _reply(("ok",) if error is None else ("error", error))
        elif kind == "close":
            db.close()
            _reply(("ok",) if error is None else ("error", error))
            return


def _write_group(db: sqlite3.Connection, group: list[dict[str, Any]], batch_rows: Any,
                 path: str) -> str | None:
    """Writes batches in one transaction; None, or the message of the one that failed.

    If the transaction fails, the batches are written again one by one, so that every
    batch before the failing one is kept.
    """
    try:
        batch_rows.write_columns(db, group)
        return None
    except sqlite3.Error:
        pass
    for columns in group:
        try:
            batch_rows.write_columns(db, [columns])
        except sqlite3.Error as exc:
            return failure(columns["batch"], path, exc)
    return None


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
