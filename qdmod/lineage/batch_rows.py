"""One batch as the lineage store holds it, and its checksum.

The same :class:`BatchRows` is made from an evaluated batch when it is written and from
the rows read back when it is checked, so a batch checks exactly when what was read is
what was written. Writing is split in two: :func:`batch_columns` is the optimiser's
part (checks and references), :meth:`BatchRows.from_columns` and :meth:`BatchRows.plan`
the writer's (thread or process; this module imports only the standard library, NumPy
and other such modules of ``qdmod.lineage``, so that the writer process can import it).

Values are normalised the way SQLite stores them: rows in id order, a NaN float is NULL
(read back as NaN), -0.0 is 0.0, no parent is NULL (read back as -1), entered and left
ids sorted. A batch's ``info`` (:attr:`qdmod.task.Evaluations.info`) is one JSON object
per row (:func:`info_texts`), stored in the ``evaluation_info`` table.
"""

from __future__ import annotations

import hashlib
import json
import math
import sqlite3
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.lineage.batch_sql import NO_PARENT, batch_checksum, write_plans
from qdmod.lineage.genomes import compress_genome
from qdmod.lineage.schema import CREATE_EVALUATION_INFO, EVENTS, STATUS_CODES

if TYPE_CHECKING:
    from qdmod.individuals import Individuals

#: The status of an evaluation that succeeded (:data:`qdmod.individuals.OK`).
_OK = STATUS_CODES[0]


def canonical_floats(values: np.ndarray) -> np.ndarray:
    """``values`` as float64 the way SQLite gives them back: one NaN, no -0.0."""
    values = np.asarray(values, dtype=np.float64)
    return np.where(np.isnan(values), np.nan, values) + 0.0


def _json_number(value: float) -> str:
    """A float as JSON: its shortest repr, NaN as null, infinities as SQLite writes them."""
    if value != value:
        return "null"
    if value in (math.inf, -math.inf):
        return "9e999" if value > 0 else "-9e999"
    return repr(value)


def info_texts(info: dict[str, np.ndarray], rows: Sequence[int] | None = None) -> list[str]:
    """A batch's info columns as one JSON object per row, as ``evaluation_info`` holds them.

    Parameters
    ----------
    info : dict of str to numpy.ndarray
        Name -> ``(n,)`` or ``(n, k)`` float64.
    rows : sequence of int, optional
        The rows in the order wanted (the batch's id order); None: as they are.

    Returns
    -------
    list of str
        ``{"name":value,...}`` per row, the columns in ``info``'s order; a value is a
        number (a list of numbers for an ``(n, k)`` column): the float's repr, which reads
        back as the same float64, bit for bit; NaN as null; infinities as ``9e999`` and
        ``-9e999`` (as SQLite's JSON functions write them; they read back as infinities).
    """
    keys = [json.dumps(name) + ":" for name in info]
    listed = [np.asarray(column, dtype=np.float64).tolist() for column in info.values()]
    n = len(listed[0]) if listed else 0
    texts = []
    for i in range(n) if rows is None else rows:
        parts = []
        for key, values in zip(keys, listed, strict=True):
            value = values[i]
            parts.append(key + ("[" + ",".join(map(_json_number, value)) + "]"
                                if isinstance(value, list) else _json_number(value)))
        texts.append("{" + ",".join(parts) + "}")
    return texts


def batch_columns(batch: Individuals, batch_index: int, evaluation: int,
                  entered: np.ndarray, left: np.ndarray, membership: str,
                  genomes: Sequence[str] | None = None, copy: bool = True) -> dict[str, Any]:
    """What a writer needs of an evaluated batch: its columns, checked, as they are.

    The optimiser's part of writing a batch, kept to checks and references (a writer
    process pickles them at once); :meth:`BatchRows.from_columns` does the rest where
    the batch is written. ``status`` and ``errors`` are None when every evaluation
    succeeded, the common case (no row then has an error text to store).

    Parameters
    ----------
    batch : Individuals
        An evaluated batch (with ids and births).
    batch_index, evaluation : int
        The batch's index and the evaluations done once it was told.
    entered, left : numpy.ndarray
        Ids that entered / left the population or archive at this batch.
    membership : {"archive", "population"}
        Names the events.
    genomes : sequence of str, optional
        One serialised genome per row (compressed by the writer); None stores none.
        The batch's ``info`` columns, if any, are passed as ``"info"`` (else None).
    copy : bool
        Copy the arrays, so that the caller may reuse them before the batch is written.

    Raises
    ------
    ValueError
        If a status is not one of :data:`~qdmod.lineage.schema.STATUS_CODES`, or
        ``genomes`` is not one text per row.
    """
    assert batch.ids is not None and batch.births is not None  # an evaluated batch
    assert batch.fitness is not None and batch.descriptors is not None
    assert batch.status is not None and batch.errors is not None
    succeeded = bool(batch.ok.all())
    if not succeeded:
        unknown = set(batch.status.tolist()) - set(STATUS_CODES)
        if unknown:
            raise ValueError(f"statuses must be among {list(STATUS_CODES)}, got "
                             f"{sorted(map(str, unknown))}")
    if genomes is not None and len(genomes) != len(batch.ids):
        raise ValueError(f"{len(genomes)} genomes for a batch of {len(batch.ids)}")
    take = np.array if copy else np.asarray
    return {"batch": int(batch_index), "evaluation": int(evaluation),
            "membership": membership, "ids": take(batch.ids), "parents": take(batch.parents),
            "births": take(batch.births), "fitness": take(batch.fitness),
            "descriptors": take(batch.descriptors), "operators": take(batch.operators),
            "status": None if succeeded else take(batch.status),
            "errors": None if succeeded else take(batch.errors),
            "entered": take(entered), "left": take(left),
            "genomes": None if genomes is None else list(genomes),
            "info": None if not batch.info else
            {name: take(column) for name, column in batch.info.items()}}


def write_columns(db: sqlite3.Connection, batches: list[dict[str, Any]]) -> list[str]:
    """Writes batches' :func:`batch_columns`, in order, in one transaction.

    What a writer, thread or process, does with the batches it is given; returns their
    checksums.
    """
    return write_plans(db, [BatchRows.from_columns(columns).plan(columns["membership"])
                            for columns in batches])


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
    info : list of str or None, or None
        Each row's info as its JSON text (:func:`info_texts`); None when the batch has
        none (or no rows).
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
    info: list[str | None] | None = None

    @classmethod
    def from_batch(cls, batch: Individuals, batch_index: int, evaluation: int,
                   entered: np.ndarray, left: np.ndarray,
                   genomes: Sequence[str] | None = None) -> BatchRows:
        """An evaluated batch as it will be stored (:func:`batch_columns`, then this).

        Raises
        ------
        ValueError
            As :func:`batch_columns`.
        """
        return cls.from_columns(batch_columns(batch, batch_index, evaluation, entered, left,
                                              "archive", genomes))

    @classmethod
    def from_columns(cls, columns: dict[str, Any]) -> BatchRows:
        """A batch's :func:`batch_columns` as stored: ordered by id, normalised.

        The writer's part of the work, on its thread or process: it also compresses
        the genomes.
        """
        ids = np.asarray(columns["ids"], dtype=np.int64)
        n = len(ids)
        order = None if n < 2 or bool(np.all(ids[1:] > ids[:-1])) \
            else np.argsort(ids, kind="stable")

        def ordered(values: Any, dtype: Any) -> np.ndarray:
            array = np.asarray(values, dtype=dtype)
            return array if order is None else array[order]

        if columns["status"] is None:  # every evaluation succeeded: no error texts
            status, errors = np.full(n, _OK, dtype=object), np.full(n, None, object)
        else:
            status = ordered(columns["status"], object)
            errors = np.full(n, None, dtype=object)
            raw_errors = ordered(columns["errors"], object)
            for i in np.flatnonzero(status != _OK).tolist():
                if raw_errors[i] is not None:
                    errors[i] = str(raw_errors[i])
        operators = ordered(columns["operators"], object)
        if not all(type(op) is str for op in set(operators.tolist())):
            operators = np.array([str(op) for op in operators], dtype=object)
        texts = columns["genomes"]
        stored: list[bytes | None] | None = None
        if texts is not None:
            rows = range(n) if order is None else order.tolist()
            stored = [compress_genome(texts[i]) for i in rows]
        info = columns.get("info")
        info_rows: list[str | None] | None = None
        if info and n:
            info_rows = list(info_texts(info, None if order is None else order.tolist()))
        return cls(
            batch=int(columns["batch"]), evaluation=int(columns["evaluation"]),
            ids=ordered(ids, np.int64),
            parents=ordered(np.asarray(columns["parents"], dtype=np.int64).reshape(-1, 2),
                            np.int64),
            births=ordered(columns["births"], np.int64),
            fitness=ordered(canonical_floats(columns["fitness"]), np.float64),
            descriptors=ordered(canonical_floats(columns["descriptors"]).reshape(n, -1),
                                np.float64),
            status=status, operators=operators, errors=errors, genomes=stored,
            entered=np.sort(np.asarray(columns["entered"], dtype=np.int64)),
            left=np.sort(np.asarray(columns["left"], dtype=np.int64)),
            info=info_rows,
        )

    def _distinct(self, texts: np.ndarray) -> set[Any]:
        """The distinct values of one of the text columns (computed once per column)."""
        cache: dict[int, set[Any]] = self.__dict__.setdefault("_distinct_values", {})
        if id(texts) not in cache:
            cache[id(texts)] = set(texts.tolist())
        return cache[id(texts)]

    def __len__(self) -> int:
        """The number of individuals in the batch."""
        return len(self.ids)

    def genomes_sha256(self) -> str | None:
        """The SHA-256 of the compressed genomes, each length-prefixed (None: none)."""
        if self.genomes is None:
            return None
        return _length_prefixed_sha256(b"qdmod.lineage.genomes\0", self.genomes)

    def info_sha256(self) -> str | None:
        """The SHA-256 of the rows' info texts, each length-prefixed (None: no info)."""
        if self.info is None:
            return None
        return _length_prefixed_sha256(
            b"qdmod.lineage.evaluation_info\0",
            (None if text is None else text.encode() for text in self.info))

    def checksum(self, previous: str | None, genomes_sha256: str | None) -> str:
        """The batch's checksum: SHA-256 of its rows, chained to the batch before.

        Parameters
        ----------
        previous : str or None
            The checksum of the batch before (None for the first batch).
        genomes_sha256 : str or None
            :meth:`genomes_sha256` of the genomes, given so that the rows can be
            checked without reading the genomes (which the store keeps next to it).

        A batch with ``info`` has it in its checksum too (:meth:`info_sha256`); one
        without has the checksum it had before info existed.
        """
        return batch_checksum(previous, self._checksum_of(genomes_sha256))

    def _checksum_of(self, genomes_sha256: str | None) -> dict[str, Any]:
        """What :func:`~qdmod.lineage.batch_sql.batch_checksum` reads of the batch."""
        texts = {"status": self.status, "operators": self.operators, "errors": self.errors}
        return {"batch": self.batch, "evaluation": self.evaluation, "ids": self.ids,
                "parents": self.parents, "births": self.births, "entered": self.entered,
                "left": self.left, "fitness": self.fitness,
                "descriptors": self.descriptors.reshape(len(self.ids), -1),
                **{name: column.tolist() if len(self._distinct(column)) > 1 else None
                   for name, column in texts.items()},
                "distinct": {name: self._distinct(column) for name, column in texts.items()},
                "genomes_sha256": genomes_sha256, "info_sha256": self.info_sha256()}

    def plan(self, membership: str) -> dict[str, Any]:
        """The batch ready for SQL (:mod:`qdmod.lineage.batch_sql`).

        Parameters
        ----------
        membership : {"archive", "population"}
            Names the events.

        Returns
        -------
        dict
            ``inserts``: ``(statement, columns, count)`` for the individuals, genomes
            and events, each column ``(kind, values)`` (see
            :func:`~qdmod.lineage.batch_sql.sql_values`); ``batch_sql`` and
            ``batch_row``: the ``batches`` row, its checksum (last) left to the writer;
            ``checksum_of``: what the writer computes it from, with the checksum of the
            batch before as the store holds it; ``batch``: the batch's index;
            ``setup``: statements run before the inserts (creating ``evaluation_info``
            if the batch has info and the table is not there yet).

        An integer or text column with one value for the whole batch (its batch, and
        often its operator, birth, status, error and second parent) is a literal of the
        statement, so only the columns that vary are bound row by row: binding is the
        part of an insertion that holds the GIL. Floats are always bound, so that
        SQLite stores them bit for bit. Only ids are bound for the events.
        """
        genomes_sha256 = self.genomes_sha256()
        n = len(self.ids)
        inserts: list[tuple[str, list[tuple[str, Any]], int]] = []
        if n:
            values, bound = [], []
            for _, kind, column, constant in self._columns():
                if constant is _VARIES:
                    values.append("?")
                    bound.append((kind, column))
                else:
                    values.append(_sql_literal(constant))
            # By position, in table order: the descriptor columns take the task's names
            # (schema 4), which this module, and the writer process, need not know.
            inserts.append((f"INSERT INTO individuals VALUES ({', '.join(values)})",
                            bound, n))
        if self.genomes is not None:
            kept = [i for i, g in enumerate(self.genomes) if g is not None]
            inserts.append(("INSERT INTO genomes VALUES (?, ?)",
                            [("int", self.ids[kept]), ("list", [self.genomes[i] for i in kept])],
                            len(kept)))
        setup = []
        if self.info is not None:
            setup.append(CREATE_EVALUATION_INFO)
            inserts.append(("INSERT INTO evaluation_info VALUES (?, ?)",
                            [("int", self.ids), ("list", self.info)], n))
        for event, ids in zip(EVENTS[membership], (self.entered, self.left), strict=True):
            if len(ids):
                inserts.append((f"INSERT INTO events VALUES ({int(self.evaluation)}, "
                                f"{int(self.batch)}, ?, {_sql_literal(event)})",
                                [("int", ids)], len(ids)))
        events = len(self.entered) + len(self.left)
        row = (self.batch, self.evaluation, n, events, int(self.ids[0]) if n else None,
               int(self.ids[-1]) if n else None, genomes_sha256, None)
        return {
            "batch": self.batch, "setup": setup, "inserts": inserts, "batch_row": row,
            "batch_sql": "INSERT INTO batches (batch, evaluation, size, events, first_id, "
                         "last_id, genomes_sha256, checksum) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            "checksum_of": self._checksum_of(genomes_sha256)}

    def _columns(self) -> list[tuple[str, str, Any, Any]]:
        """``(name, kind, values, constant)`` per ``individuals`` column, in table order.

        ``constant`` is the column's one value when it is an integer or text column
        with a single value, else ``_VARIES``.
        """
        def ints(array: np.ndarray, kind: str = "int") -> tuple[str, Any, Any]:
            single = len(array) and bool(np.all(array == array[0]))
            constant = _VARIES if not single else (
                None if kind == "parent" and array[0] == NO_PARENT else int(array[0]))
            return kind, np.ascontiguousarray(array), constant

        def texts(array: np.ndarray) -> tuple[str, Any, Any]:
            distinct = self._distinct(array)
            constant = next(iter(distinct)) if len(distinct) == 1 else _VARIES
            return "list", array.tolist() if constant is _VARIES else None, constant

        def floats(array: np.ndarray) -> tuple[str, Any, Any]:
            return "float", np.ascontiguousarray(array), _VARIES

        columns = [("id", *ints(self.ids)), ("parent_0", *ints(self.parents[:, 0], "parent")),
                   ("parent_1", *ints(self.parents[:, 1], "parent")),
                   ("operator", *texts(self.operators)), ("birth", *ints(self.births)),
                   ("batch", "int", None, self.batch), ("fitness", *floats(self.fitness))]
        columns += [(f"descriptor {j}", *floats(column))  # the table's names: the task's
                    for j, column in enumerate(self.descriptors.T)]
        return [*columns, ("status", *texts(self.status)), ("error", *texts(self.errors))]


def _length_prefixed_sha256(tag: bytes, items: Iterable[bytes | None]) -> str:
    """SHA-256 of ``tag`` then each item, length-prefixed (8 bytes of 0xff for None)."""
    digest = hashlib.sha256(tag)
    for item in items:
        if item is None:
            digest.update(b"\xff" * 8)
        else:
            digest.update(len(item).to_bytes(8, "little") + item)
    return digest.hexdigest()
