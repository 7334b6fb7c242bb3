"""The lineage writer process, which writes planned batches into a lineage store.

The writing itself (plans, SQL values, checksums, :func:`write_plans`) is
:mod:`qdmod.lineage.batch_sql`'s, which :mod:`qdmod.lineage.batch_rows` imports; its
names are importable from here as before.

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

import os
import pickle
import select
import signal
import sqlite3
import struct
import sys
import time
import types
from typing import Any


def _bare_packages() -> None:
    """Enters ``qdmod`` and ``qdmod.lineage`` as bare packages over their folders.

    Run as a file (the writer process), this module imports the few modules of
    ``qdmod.lineage`` it needs without running ``qdmod/__init__.py``, which takes
    seconds and pulls in pyribs, pandas and PyBullet.
    """
    here = os.path.dirname(os.path.abspath(__file__))
    if sys.path and os.path.abspath(sys.path[0]) == here:
        sys.path.pop(0)  # the script's folder: its modules are imported as qdmod.lineage's
    for name, folder in (("qdmod", os.path.dirname(here)), ("qdmod.lineage", here)):
        if name not in sys.modules:
            package = types.ModuleType(name)
            package.__path__ = [folder]
            sys.modules[name] = package


if __name__ != "qdmod.lineage._write_batches":  # run as a file: the writer process
    _bare_packages()

# the writing of plans lives in batch_sql (which batch_rows imports); kept importable here
from qdmod.lineage.batch_sql import (  # noqa: E402
    ADVICE,
    NO_PARENT,
    apply_plan,
    batch_checksum,
    connect,
    failure,
    packed,
    sql_values,
    text_column_bytes,
    unpacked,
    write_plans,
)

__all__ = ["ADVICE", "GROUP_BATCHES", "NO_PARENT", "POLL_SECONDS", "apply_plan",
           "batch_checksum", "connect", "failure", "framed", "main", "packed",
           "sql_values", "text_column_bytes", "unpacked", "write_plans"]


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
    that only ``batch_rows`` and what it imports (``batch_sql``, ``genomes`` and
    ``schema``: the standard library and NumPy) are loaded: about 0.1 s, where
    ``import qdmod`` takes seconds and pulls in pyribs, pandas and PyBullet.
    """
    _bare_packages()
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
