"""Writes planned batches into a lineage store: SQL values, plans, checksums, connections.

A *plan* (:meth:`qdmod.lineage.batch_rows.BatchRows.plan`) is a batch ready for SQL:
its statements, the columns they bind (NumPy arrays, converted to SQL values here) and
the ``batches`` row with its checksum. :func:`write_plans` writes them in one
transaction; :func:`packed` and :func:`unpacked` are a batch's columns as the writer
process is sent them. Used in the optimiser's process (the thread writer, the store) and
in the writer process (:mod:`qdmod.lineage._write_batches`), so this module imports
only the standard library and NumPy.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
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
