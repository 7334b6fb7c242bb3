"""A lineage store's batches read back one by one, each checked against its checksum.

:func:`checked_batches` is how every whole-table read of a
:class:`~qdmod.lineage.LineageStore` (and :meth:`~qdmod.lineage.LineageStore.verify`)
reads the file: the batches in order, each rebuilt from its rows
(:func:`~qdmod.lineage.stored_rows.batch_rows`) and its checksum computed again,
chained to the one before it (:meth:`~qdmod.lineage.batch_rows.BatchRows.checksum`), so
a changed, removed or reordered row, or a missing batch, is a ``LineageError`` naming
the first batch it breaks.
"""

from __future__ import annotations

import contextlib
import sqlite3
from collections.abc import Callable, Generator, Iterator
from typing import Any

from qdmod.errors import LineageError, one_line
from qdmod.lineage.batch_rows import BatchRows
from qdmod.lineage.schema import EVENTS, quoted
from qdmod.lineage.store_file import ADVICE, StoreFile, has_info_table
from qdmod.lineage.stored_rows import batch_column, batch_rows

#: Opens a read of the store: its connection once every queued batch is written.
Reading = Callable[[], contextlib.AbstractContextManager[sqlite3.Connection]]


class _Damaged(Exception):
    """A batch whose rows are not the rows it was written with (internal)."""

    def __init__(self, batch: int, problem: str) -> None:
        super().__init__(problem)
        self.batch, self.problem = batch, problem


def checked_batches(file: StoreFile, reading: Reading, genomes: bool = False,
                    batches: int | None = None,
                    first: int = 0) -> Generator[BatchRows, None, None]:
    """The stored batches from ``first`` (before ``batches`` if given), each checked.

    Parameters
    ----------
    file : StoreFile
        The store's file (its path, descriptor columns and membership).
    reading : callable
        Opens the read (the store's connection, its lock held until the last batch).
    genomes : bool
        Read (and check) the genomes too.
    batches : int, optional
        Stop before batch ``batches``; without it, rows after the last batch are an
        error.
    first : int
        The first batch read (its checksum chained to the stored one before it).

    Raises
    ------
    LineageError
        Naming the file and the first batch that is missing, or whose rows do not
        match its checksum.
    """
    try:
        yield from _read(file, reading, genomes, batches, first)
    except _Damaged as damage:
        raise LineageError(f"batch {damage.batch} of lineage store {file.path} "
                           f"{damage.problem}: the file was changed after the run wrote "
                           f"it; {ADVICE}") from None
    except (ValueError, TypeError) as exc:
        raise LineageError(f"lineage store {file.path} holds a malformed row "
                           f"({one_line(exc)}); {ADVICE}") from None


def _read(file: StoreFile, reading: Reading, genomes: bool, upto: int | None,
          first: int) -> Iterator[BatchRows]:
    """:func:`checked_batches`'s reading; raises :class:`_Damaged`."""
    d = len(file.descriptor_names)
    columns = ("i.id, IFNULL(i.parent_0, -1), IFNULL(i.parent_1, -1), i.birth, i.batch, "
               "i.fitness, " + "".join(f"i.{quoted(c)}, " for c in file.descriptor_columns)
               + "i.status, i.operator, i.error" + (", g.genome" if genomes else ""))
    join = " LEFT JOIN genomes g ON g.id = i.id" if genomes else ""
    limit = "" if upto is None else f" AND batch < {int(upto)}"
    with reading() as db:
        info = has_info_table(db)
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
        membership = file.membership or "archive"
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


def verify(file: StoreFile, reading: Reading, batches: int | None) -> int:
    """Checks the stored batches, genomes included (``batches``: the first so many).

    Returns the number of batches checked; ``LineageError`` for the first that is
    missing or does not match its checksum, or if fewer than ``batches`` are stored.
    """
    count = sum(1 for _ in checked_batches(file, reading, genomes=True, batches=batches))
    if batches is not None and count < batches:
        raise LineageError(f"lineage store {file.path} holds {count} batches, not the "
                           f"{batches} expected: batches were removed after the run "
                           f"wrote them; {ADVICE}")
    return count
