"""Stores of schema versions 1 and 2 (qdmod 0.1 and 0.2.dev): read, and migrated.

Those stores held one row per *batch* in ``batches``, its columns packed into blobs
(int64/float64 arrays as little-endian bytes, status as int8 codes, operators as JSON
``[vocabulary, hex of int64 codes]``, errors as JSON ``{row: text}``, genomes as a JSON
list), and filled ``individuals``/``events`` only when asked to. Version 2 chained a
checksum to every batch (:func:`legacy_row_checksum`).

:func:`migrate` rewrites such a store as the current schema
(:data:`~qdmod.lineage.schema.SCHEMA_VERSION`) in one transaction: every batch is
checked against its old checksum, unpacked into rows, and given a checksum of schema 3
(which schema 4 keeps: it only renamed the descriptor columns);
the old checksum is kept in ``batches.legacy_checksum``, so that a checkpoint written
before the migration still knows its store.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from qdmod.errors import one_line
from qdmod.individuals import Individuals
from qdmod.lineage.batch_rows import BatchRows
from qdmod.lineage.batch_sql import apply_plan
from qdmod.lineage.schema import (
    EVENTS,
    SCHEMA_VERSION,
    STATUS_CODES,
    create_tables,
)

#: The packed columns of a schema-1/2 ``batches`` row, in table order.
LEGACY_COLUMNS = ("batch", "evaluation", "size", "ids", "parents", "births", "fitness",
                  "descriptors", "status", "operators", "errors", "genomes", "entered",
                  "left")


class _LegacyBatchError(ValueError):
    """A batch of an old store that is missing, malformed or fails its old checksum.

    Attributes
    ----------
    batch : int
        The batch.
    problem : str
        What is wrong with it, e.g. "does not match its checksum".
    """

    def __init__(self, batch: int, problem: str) -> None:
        super().__init__(f"batch {batch} {problem}")
        self.batch, self.problem = batch, problem


def legacy_row_checksum(previous: str | None, row: Sequence[Any]) -> str:
    """A schema-2 batch's checksum: SHA-256 of its packed row, chained to the one before."""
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


def _unpack(blob: bytes, dtype: type) -> np.ndarray:
    return np.frombuffer(blob, dtype=np.dtype(dtype).newbyteorder("<")).astype(dtype)


def _batch(row: Sequence[Any], d: int) -> tuple[Individuals, list[str] | None,
                                                np.ndarray, np.ndarray]:
    """One packed row as an evaluated batch, its genomes' texts and its events."""
    (_, _, size, ids, parents, births, fitness, descriptors, status, operators, errors,
     genomes, entered, left) = row
    vocabulary, codes = json.loads(operators)
    error_column = np.full(size, None, dtype=object)
    for index, text in json.loads(errors).items():
        error_column[int(index)] = text
    batch = Individuals(
        genomes=np.zeros((size, 0)),
        parents=_unpack(parents, np.int64).reshape(size, 2),
        operators=np.array(vocabulary, dtype=object)[_unpack(bytes.fromhex(codes), np.int64)],
        ids=_unpack(ids, np.int64), births=_unpack(births, np.int64),
        fitness=_unpack(fitness, np.float64),
        descriptors=_unpack(descriptors, np.float64).reshape(size, d),
        status=np.array(STATUS_CODES, dtype=object)[np.frombuffer(status, dtype=np.int8)],
        errors=error_column,
    )
    texts = None if genomes is None else [str(g) for g in json.loads(genomes)]
    return batch, texts, _unpack(entered, np.int64), _unpack(left, np.int64)


def legacy_batches(db: sqlite3.Connection, d: int,
                   table: str = "batches") -> Iterator[tuple[BatchRows, str | None]]:
    """Every batch of an old store's ``table``, checked, as BatchRows and its old checksum.

    Raises
    ------
    _LegacyBatchError
        Naming the batch that is missing, malformed or does not match its checksum.
    """
    checked = "checksum" in {row[1] for row in db.execute(f"PRAGMA table_info({table})")}
    columns = ", ".join((*LEGACY_COLUMNS, "checksum") if checked else LEGACY_COLUMNS)
    previous = None
    for expected, stored in enumerate(db.execute(
            f"SELECT {columns} FROM {table} ORDER BY batch")):
        row, checksum = (stored[:-1], stored[-1]) if checked else (stored, None)
        if row[0] != expected:
            raise _LegacyBatchError(expected, f"is missing (the next is {row[0]})")
        if checksum is not None and checksum != legacy_row_checksum(previous, row):
            raise _LegacyBatchError(expected, "does not match its checksum")
        try:
            batch, texts, entered, left = _batch(row, d)
            rows = BatchRows.from_batch(batch, row[0], row[1], entered, left, texts)
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            raise _LegacyBatchError(expected, f"is malformed ({type(exc).__name__}: "
                                             f"{one_line(exc)})") from None
        previous = checksum
        yield rows, checksum


def migrate(db: sqlite3.Connection, descriptor_names: list[str], membership: str) -> int:
    """Rewrites an old store as the current schema; returns the number of batches moved.

    Runs inside a transaction it begins and leaves open: the caller seals ``meta``
    anew (``materialized_batches`` is gone, ``schema_version`` is the current one) and
    commits, or
    rolls back.

    Raises
    ------
    _LegacyBatchError
        If a batch is missing, malformed or fails its old checksum (then the
        transaction is rolled back and nothing has changed).
    """
    membership = membership if membership in EVENTS else "archive"
    d = len(descriptor_names)
    db.execute("BEGIN")
    try:
        db.execute("ALTER TABLE batches RENAME TO legacy_batches")
        for table in ("individuals", "events", "genomes"):
            db.execute(f"DROP TABLE IF EXISTS {table}")  # the old materialised copies
        create_tables(db, descriptor_names)
        writer = db.cursor()
        moved = 0
        for rows, legacy in legacy_batches(db, d, table="legacy_batches"):
            plan = rows.plan(membership)
            plan["batch_sql"] = ("INSERT INTO batches (batch, evaluation, size, events, "
                                 "first_id, last_id, genomes_sha256, legacy_checksum, "
                                 "checksum) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)")
            row = plan["batch_row"]  # the checksum it had beside the new one (still last)
            plan["batch_row"] = (*row[:-1], legacy, row[-1])
            apply_plan(writer, plan)
            moved += 1
        db.execute("DROP TABLE legacy_batches")
        db.execute("DELETE FROM meta WHERE key = 'materialized_batches'")
        db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)",
                   (json.dumps(SCHEMA_VERSION),))
    except BaseException:
        db.rollback()
        raise
    return moved
