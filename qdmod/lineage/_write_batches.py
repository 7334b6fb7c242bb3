"""Writes planned batches into a lineage store, in the optimiser's process or in a child.

A *plan* (:meth:`qdmod.lineage.batch_rows.BatchRows.plan`) is a batch ready for SQL:
its statements, the columns they bind (NumPy arrays, converted to SQL values here) and
the ``batches`` row with its checksum. :func:`write_plan` writes one in one
transaction.

Run as a script (``python _write_batches.py STORE``), this file is the lineage writer
process: it reads pickled messages from its standard input, written by
:class:`qdmod.lineage.writer_process.ProcessWriter` in the optimiser's process (its
parent, which made every byte of them; nothing else is ever unpickled), and writes the
batches with a connection of its own, so that SQLite's work, and the GIL it needs
between rows, are on another core. It imports only the standard library and NumPy (not
qdmod, whose import takes seconds), and it stops, without writing what is left, when
its parent is gone.

Messages: ``("batch", plan)``; ``("flush",)``, answered with ``("ok",)`` or
``("error", message)`` on its standard output once every batch before it is written (or
one failed: then no later batch is written); ``("close",)``.
"""

from __future__ import annotations

import os
import pickle
import signal
import sqlite3
import sys
from itertools import repeat
from typing import Any

import numpy as np

#: The end of the message of a batch that could not be written.
ADVICE = "(is the disk full or the directory read-only?); the batches before it are intact"


def sql_values(kind: str, values: Any) -> list[Any]:
    """A planned column as SQL values.

    ``kind`` is "int" (int64 array), "parent" (int64, -1 for none: NULL), "float"
    (float64, NaN: NULL) or "list" (values as they are).
    """
    if kind == "list":
        return list(values)
    listed = values.tolist()
    if kind == "parent" and (values == -1).any():
        return [None if v == -1 else v for v in listed]
    if kind == "float" and np.isnan(values).any():
        return [None if v != v else v for v in listed]
    return listed


def apply_plan(db: sqlite3.Connection | sqlite3.Cursor, plan: dict[str, Any]) -> None:
    """Executes one planned batch's statements (inside the caller's transaction)."""
    for statement, columns, count in plan["inserts"]:
        if columns:
            rows: Any = zip(*(sql_values(kind, values) for kind, values in columns),
                            strict=True)
        else:
            rows = repeat((), count)
        db.executemany(statement, rows)
    db.execute(plan["batch_sql"], plan["batch_row"])


def write_plan(db: sqlite3.Connection, plan: dict[str, Any]) -> None:
    """Writes one planned batch in one transaction (rolled back if anything fails)."""
    db.execute("BEGIN IMMEDIATE")
    try:
        apply_plan(db, plan)
    except BaseException:
        try:
            db.execute("ROLLBACK")
        except sqlite3.Error:
            pass
        raise
    db.execute("COMMIT")


def connect(path: str) -> sqlite3.Connection:
    """The writer's connection: autocommit (transactions are explicit), WAL."""
    db = sqlite3.connect(path, isolation_level=None, timeout=60)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    return db


def _reply(message: tuple[Any, ...]) -> None:
    sys.stdout.buffer.write(pickle.dumps(message))
    sys.stdout.buffer.flush()


def main(path: str) -> None:
    """The writer process: writes the batches its parent sends until told to close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    parent = os.getppid()
    db = connect(path)
    error: str | None = None
    source = sys.stdin.buffer
    try:
        while True:
            try:
                message = pickle.load(source)
            except EOFError:  # the parent is gone
                return
            kind = message[0]
            if kind == "batch":
                if error is not None:
                    continue
                if os.getppid() != parent:  # orphaned: a resumed run may own the store
                    return
                plan = message[1]
                try:
                    write_plan(db, plan)
                except sqlite3.Error as exc:
                    text = " ".join(str(exc).split())
                    error = (f"could not write batch {plan['batch']} to lineage store {path}: "
                             f"{text} {ADVICE}")
            elif kind == "flush":
                _reply(("ok",) if error is None else ("error", error))
            elif kind == "close":
                _reply(("ok",) if error is None else ("error", error))
                return
    finally:
        db.close()


if __name__ == "__main__":
    main(sys.argv[1])
