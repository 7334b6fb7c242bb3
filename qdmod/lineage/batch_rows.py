"""One batch as the lineage store holds it, and its checksum.

The same :class:`BatchRows` is made from an evaluated batch when it is written
(:meth:`BatchRows.from_batch`) and from the rows read back when it is checked, so a
batch checks exactly when what was read is what was written. Values are normalised the
way SQLite stores them: rows in id order, a NaN float is NULL (read back as NaN), -0.0
is 0.0, no parent is NULL (read back as -1), entered and left ids sorted.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qdmod.individuals import NO_PARENT, Individuals
from qdmod.lineage.genomes import compress_genome
from qdmod.lineage.schema import EVENTS, STATUS_CODES

_INT = np.dtype("<i8")
_FLOAT = np.dtype("<f8")


def canonical_floats(values: np.ndarray) -> np.ndarray:
    """``values`` as float64 the way SQLite gives them back: one NaN, no -0.0."""
    values = np.asarray(values, dtype=np.float64)
    return np.where(np.isnan(values), np.nan, values) + 0.0


def _sql_floats(values: np.ndarray) -> list[float | None]:
    """A float column as SQL values: NaN as None (SQLite stores NULL for it anyway)."""
    listed = values.tolist()
    if np.isnan(values).any():
        return [None if v != v else v for v in listed]
    return listed


def _sql_parents(values: np.ndarray) -> list[int | None]:
    """A parent column as SQL values: no parent as None."""
    listed = values.tolist()
    if (values == NO_PARENT).any():
        return [None if v == NO_PARENT else v for v in listed]
    return listed


def _text_column_bytes(values: np.ndarray) -> bytes:
    """A text column (str or None per row) as unambiguous bytes for the checksum."""
    distinct = set(values.tolist())
    if len(distinct) == 1:  # the common case: one operator, status, error for the batch
        return json.dumps([len(values), next(iter(distinct))]).encode()
    return json.dumps(values.tolist()).encode()


#: The ``constant`` of a column whose values differ (see ``BatchRows._columns``).
_VARIES = object()


def _sql_literal(value: Any) -> str:
    """``value`` (None, an int or a str) as an SQL literal."""
    if value is None:
        return "NULL"
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(int(value))


@dataclass(frozen=True)
class BatchRows:
    """The rows of one batch: its individuals (by ascending id) and its events.

    Attributes
    ----------
    batch, evaluation : int
        The batch's index and the evaluations done once it was told.
    ids, births : numpy.ndarray
        ``(n,)`` int64, ids ascending.
    parents : numpy.ndarray
        ``(n, 2)`` int64, :data:`~qdmod.individuals.NO_PARENT` for none.
    fitness : numpy.ndarray
        ``(n,)`` float64, NaN where the evaluation failed.
    descriptors : numpy.ndarray
        ``(n, d)`` float64.
    status, operators, errors : numpy.ndarray
        ``(n,)`` object: str, str, and str or None.
    genomes : list of bytes or None, or None
        The compressed genomes (:mod:`qdmod.lineage.genomes`); None when not stored.
    entered, left : numpy.ndarray
        Sorted int64 ids that entered / left the population or archive at this batch.
    """

    batch: int
    evaluation: int
    ids: np.ndarray
    parents: np.ndarray
    births: np.ndarray
    fitness: np.ndarray
    descriptors: np.ndarray
    status: np.ndarray
    operators: np.ndarray
    errors: np.ndarray
    genomes: list[bytes | None] | None
    entered: np.ndarray
    left: np.ndarray

    @classmethod
    def from_batch(cls, batch: Individuals, batch_index: int, evaluation: int,
                   entered: np.ndarray, left: np.ndarray,
                   genomes: Sequence[str] | None = None) -> BatchRows:
        """An evaluated batch as it will be stored (copies; compresses the genomes).

        Raises
        ------
        ValueError
            If a status is not one of :data:`~qdmod.lineage.schema.STATUS_CODES`, or
            ``genomes`` is not one text per row.
        """
        assert batch.ids is not None and batch.births is not None  # an evaluated batch
        assert batch.fitness is not None and batch.descriptors is not None
        assert batch.status is not None and batch.errors is not None
        ids = np.asarray(batch.ids, dtype=np.int64)
        order = None if len(ids) < 2 or bool(np.all(ids[1:] > ids[:-1])) \
            else np.argsort(ids, kind="stable")

        def ordered(values: Any, dtype: Any) -> np.ndarray:
            array = np.asarray(values, dtype=dtype)
            return array.copy() if order is None else array[order]

        status = ordered(batch.status, object)
        unknown = set(status.tolist()) - set(STATUS_CODES)
        if unknown:
            raise ValueError(f"statuses must be among {list(STATUS_CODES)}, got "
                             f"{sorted(map(str, unknown))}")
        errors = np.full(len(ids), None, dtype=object)
        failed = np.flatnonzero(status != "ok")
        if len(failed):
            raw_errors = ordered(batch.errors, object)
            for i in failed.tolist():
                if raw_errors[i] is not None:
                    errors[i] = str(raw_errors[i])
        operators = ordered(batch.operators, object)
        if not all(type(op) is str for op in set(operators.tolist())):
            operators = np.array([str(op) for op in operators], dtype=object)
        stored: list[bytes | None] | None = None
        if genomes is not None:
            if len(genomes) != len(ids):
                raise ValueError(f"{len(genomes)} genomes for a batch of {len(ids)}")
            rows = range(len(ids)) if order is None else order.tolist()
            stored = [compress_genome(genomes[i]) for i in rows]
        return cls(
            batch=int(batch_index), evaluation=int(evaluation),
            ids=ordered(ids, np.int64),
            parents=ordered(np.asarray(batch.parents, dtype=np.int64).reshape(-1, 2), np.int64),
            births=ordered(batch.births, np.int64),
            fitness=ordered(canonical_floats(batch.fitness), np.float64),
            descriptors=ordered(canonical_floats(batch.descriptors).reshape(len(ids), -1),
                                np.float64),
            status=status, operators=operators, errors=errors, genomes=stored,
            entered=np.sort(np.asarray(entered, dtype=np.int64)),
            left=np.sort(np.asarray(left, dtype=np.int64)),
        )

    def __len__(self) -> int:
        """The number of individuals in the batch."""
        return len(self.ids)

    def genomes_sha256(self) -> str | None:
        """The SHA-256 of the compressed genomes, each length-prefixed (None: none)."""
        if self.genomes is None:
            return None
        digest = hashlib.sha256(b"qdmod.lineage.genomes\0")
        for blob in self.genomes:
            if blob is None:
                digest.update(b"\xff" * 8)
            else:
                digest.update(len(blob).to_bytes(8, "little") + blob)
        return digest.hexdigest()

    def checksum(self, previous: str | None, genomes_sha256: str | None) -> str:
        """The batch's checksum: SHA-256 of its rows, chained to the batch before.

        Parameters
        ----------
        previous : str or None
            The checksum of the batch before (None for the first batch).
        genomes_sha256 : str or None
            :meth:`genomes_sha256` of the genomes, given so that the rows can be
            checked without reading the genomes (which the store keeps next to it).
        """
        n, d = self.descriptors.shape if len(self.ids) else (0, self.descriptors.shape[-1])
        digest = hashlib.sha256(b"qdmod.lineage.batch.3\0")
        digest.update((previous or "").encode() + b"\0")
        digest.update(np.array([self.batch, self.evaluation, n, d, len(self.entered),
                                len(self.left)], dtype=_INT).tobytes())
        for ints in (self.ids, self.parents, self.births, self.entered, self.left):
            digest.update(np.ascontiguousarray(ints, dtype=_INT).tobytes())
        for floats in (self.fitness, self.descriptors):
            digest.update(np.ascontiguousarray(floats, dtype=_FLOAT).tobytes())
        for texts in (self.status, self.operators, self.errors):
            digest.update(_text_column_bytes(texts))
        digest.update((genomes_sha256 or "").encode())
        return digest.hexdigest()

    def insert(self, db: sqlite3.Connection | sqlite3.Cursor) -> None:
        """Inserts the ``individuals`` rows (inside the caller's transaction).

        An integer or text column with one value for the whole batch (its batch, and
        often its operator, birth, status, error and second parent) is written as a
        literal of the statement, so only the columns that vary are bound row by row:
        binding is the part of an insertion that holds the GIL. Floats are always
        bound, so that SQLite stores them bit for bit.
        """
        if not len(self.ids):
            return
        names, values, bound = [], [], []
        for name, column, constant in self._columns():
            names.append(name)
            if constant is _VARIES:
                values.append("?")
                bound.append(column())
            else:
                values.append(_sql_literal(constant))
        statement = (f"INSERT INTO individuals ({', '.join(names)}) "
                     f"VALUES ({', '.join(values)})")
        db.executemany(statement, zip(*bound, strict=True))

    def _columns(self) -> list[tuple[str, Any, Any]]:
        """``(name, values, constant)`` per ``individuals`` column, in table order.

        ``values()`` gives the column as SQL values; ``constant`` is its one value when
        it is an integer or text column with a single value, else ``_VARIES``.
        """
        def ints(array: np.ndarray, parents: bool = False) -> tuple[Any, Any]:
            single = len(array) and bool(np.all(array == array[0]))
            constant = _VARIES if not single else (
                None if parents and array[0] == NO_PARENT else int(array[0]))
            return ((lambda: _sql_parents(array)) if parents else array.tolist), constant

        def texts(array: np.ndarray) -> tuple[Any, Any]:
            listed = array.tolist()
            distinct = set(listed)
            constant = next(iter(distinct)) if len(distinct) == 1 else _VARIES
            return (lambda: listed), constant

        def floats(array: np.ndarray) -> tuple[Any, Any]:
            return (lambda: _sql_floats(array)), _VARIES

        columns = [("id", *ints(self.ids)), ("parent_0", *ints(self.parents[:, 0], True)),
                   ("parent_1", *ints(self.parents[:, 1], True)),
                   ("operator", *texts(self.operators)), ("birth", *ints(self.births)),
                   ("batch", lambda: [self.batch] * len(self.ids), self.batch),
                   ("fitness", *floats(self.fitness))]
        columns += [(f"descriptor_{j}", *floats(column))
                    for j, column in enumerate(self.descriptors.T)]
        return [*columns, ("status", *texts(self.status)), ("error", *texts(self.errors))]

    def genome_rows(self) -> list[tuple[int, bytes]]:
        """The ``genomes`` rows: (id, compressed genome) of each stored genome."""
        if self.genomes is None:
            return []
        return [(i, g) for i, g in zip(self.ids.tolist(), self.genomes, strict=True)
                if g is not None]

    def insert_events(self, db: sqlite3.Connection | sqlite3.Cursor, membership: str) -> int:
        """Inserts the ``events`` rows; returns how many.

        Entering events before leaving ones, each in id order. Only the ids are bound;
        the evaluation, batch and event are literals of the statement.
        """
        for event, ids in zip(EVENTS[membership], (self.entered, self.left), strict=True):
            if len(ids):
                db.executemany(f"INSERT INTO events VALUES ({int(self.evaluation)}, "
                               f"{int(self.batch)}, ?, {_sql_literal(event)})",
                               [(i,) for i in ids.tolist()])
        return len(self.entered) + len(self.left)
