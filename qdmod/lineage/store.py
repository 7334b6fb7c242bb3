"""The lineage store: every individual of a run and its membership events, in SQLite.

One file per run, in WAL mode, one transaction per batch: a run killed at any moment
leaves a store that opens and holds every batch committed before the kill.

Tables
------
``meta(key TEXT PRIMARY KEY, value TEXT)``
    ``schema_version``, ``descriptor_names`` (JSON list), ``strategy``, ``config`` (the
    run's configuration as JSON), ``membership`` ("archive" or "population").
``individuals``
    One row per evaluated individual: ``id``, ``parent_0``, ``parent_1`` (NULL for none),
    ``operator``, ``birth`` (evaluations done when it was created), ``batch``,
    ``fitness`` (NULL when the evaluation failed), ``descriptor_0`` ...,
    ``status`` ("ok", "failed", "unstable"), ``error`` and ``genome`` (text, or NULL
    when genomes are not stored).
``events``
    ``(evaluation, batch, id, event)``: the individual entered ("inserted" into an
    archive, "survived" into a population) or left ("replaced" in an archive,
    "removed" from a population) once ``evaluation`` evaluations were done.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.individuals import NO_PARENT, Individuals

SCHEMA_VERSION = 1
#: Event names by membership kind: (entering, leaving).
EVENTS = {"archive": ("inserted", "replaced"), "population": ("survived", "removed")}
ENTER_EVENTS = tuple(e for e, _ in EVENTS.values())
LEAVE_EVENTS = tuple(e for _, e in EVENTS.values())


class LineageError(RuntimeError):
    """A lineage file that cannot be opened or does not hold a qdmod lineage."""


def _nullable_parents(parents: np.ndarray) -> list[list[int | None]]:
    out = parents.tolist()
    for row in out:
        for k in (0, 1):
            if row[k] == NO_PARENT:
                row[k] = None
    return out


class LineageStore:
    """An SQLite lineage file, for writing during a run and for queries afterwards.

    Parameters
    ----------
    path : str or Path
        The SQLite file. Created (with its schema) if missing.
    descriptor_names : sequence of str, optional
        Required when creating a new store.
    readonly : bool
        Open an existing store for queries only.
    """

    def __init__(
        self,
        path: str | Path,
        descriptor_names: Sequence[str] | None = None,
        readonly: bool = False,
    ) -> None:
        self.path = Path(path)
        self._closed = False
        self._readonly = readonly
        exists = self.path.exists() and self.path.stat().st_size > 0
        if readonly and not exists:
            raise LineageError(f"no lineage store at {self.path}")
        try:
            if readonly:
                uri = f"file:{self.path.resolve()}?mode=ro"
                self._db = sqlite3.connect(uri, uri=True)
            else:
                self._db = sqlite3.connect(self.path)
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute("PRAGMA synchronous=NORMAL")
            if exists:
                names = self._read_meta().get("descriptor_names")
                if names is None:
                    raise LineageError(f"{self.path} is not a qdmod lineage store")
                self.descriptor_names = list(json.loads(names))
            else:
                if descriptor_names is None:
                    raise ValueError("descriptor_names are needed to create a lineage store")
                self.descriptor_names = list(descriptor_names)
                self._create()
        except sqlite3.DatabaseError as exc:
            raise LineageError(f"cannot open lineage store {self.path}: {exc}") from exc
        d = len(self.descriptor_names)
        self._descriptor_columns = [f"descriptor_{j}" for j in range(d)]
        columns = ["id", "parent_0", "parent_1", "operator", "birth", "batch", "fitness",
                   *self._descriptor_columns, "status", "error", "genome"]
        self._insert_individuals = (
            f"INSERT INTO individuals ({', '.join(columns)}) "
            f"VALUES ({', '.join('?' * len(columns))})"
        )

    # -- schema --------------------------------------------------------------------

    def _create(self) -> None:
        d_cols = "".join(f", descriptor_{j} REAL" for j in range(len(self.descriptor_names)))
        with self._db:
            self._db.executescript(
                f"""
                CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT);
                CREATE TABLE individuals (
                    id INTEGER PRIMARY KEY, parent_0 INTEGER, parent_1 INTEGER,
                    operator TEXT, birth INTEGER, batch INTEGER, fitness REAL{d_cols},
                    status TEXT, error TEXT, genome TEXT);
                CREATE TABLE events (
                    evaluation INTEGER, batch INTEGER, id INTEGER, event TEXT);
                CREATE INDEX events_by_id ON events (id);
                CREATE INDEX events_by_evaluation ON events (evaluation);
                """
            )
            self._db.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [("schema_version", str(SCHEMA_VERSION)),
                 ("descriptor_names", json.dumps(self.descriptor_names))],
            )

    def _read_meta(self) -> dict[str, str]:
        try:
            return dict(self._conn.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.OperationalError as exc:
            raise LineageError(f"{self.path} is not a qdmod lineage store: {exc}") from exc

    @property
    def meta(self) -> dict[str, Any]:
        """The ``meta`` table, JSON values decoded."""
        out: dict[str, Any] = {}
        for key, value in self._read_meta().items():
            try:
                out[key] = json.loads(value)
            except json.JSONDecodeError:
                out[key] = value
        return out

    def set_meta(self, **values: Any) -> None:
        """Stores JSON-serialisable values in the ``meta`` table."""
        with self._db:
            self._db.executemany(
                "INSERT OR REPLACE INTO meta VALUES (?, ?)",
                [(k, json.dumps(v, default=str)) for k, v in values.items()],
            )

    # -- writing -------------------------------------------------------------------

    def write_batch(
        self,
        batch: Individuals,
        batch_index: int,
        evaluation: int,
        entered: np.ndarray,
        left: np.ndarray,
        membership: str = "archive",
        genomes: Iterable[str | None] | None = None,
    ) -> None:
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
            Names the events.
        genomes : iterable of str or None, optional
            One serialised genome per row; None stores no genomes.
        """
        if self._readonly or self._closed:
            raise LineageError(f"lineage store {self.path} is not open for writing")
        n = len(batch)
        enter, leave = EVENTS[membership]
        status = batch.status.tolist()
        fitness = [None if s != "ok" else f for s, f in zip(status, batch.fitness.tolist(),
                                                            strict=True)]
        descriptors = np.where(np.isfinite(batch.descriptors), batch.descriptors, np.nan)
        descriptor_rows = [[None if d != d else d for d in row] for row in descriptors.tolist()]
        genome_column = [None] * n if genomes is None else list(genomes)
        rows = [
            (i, p[0], p[1], op, b, batch_index, f, *d, s, e, g)
            for i, p, op, b, f, d, s, e, g in zip(
                batch.ids.tolist(), _nullable_parents(batch.parents), batch.operators.tolist(),
                batch.births.tolist(), fitness, descriptor_rows, status,
                batch.errors.tolist(), genome_column, strict=True,
            )
        ]
        events = [(evaluation, batch_index, int(i), enter) for i in entered.tolist()]
        events += [(evaluation, batch_index, int(i), leave) for i in left.tolist()]
        with self._db:
            self._db.executemany(self._insert_individuals, rows)
            self._db.executemany("INSERT INTO events VALUES (?, ?, ?, ?)", events)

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

        Queries still work afterwards: they reopen the file read-only.
        """
        self._db.close()
        self._closed = True

    @property
    def _conn(self) -> sqlite3.Connection:
        if self._closed:
            self._db = sqlite3.connect(f"file:{self.path.resolve()}?mode=ro", uri=True)
            self._closed = False
            self._readonly = True
        return self._db

    def __enter__(self) -> LineageStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- queries -------------------------------------------------------------------

    def _frame(self, sql: str, params: Sequence[Any] = ()) -> pd.DataFrame:
        frame = pd.read_sql_query(sql, self._conn, params=params)
        renames = dict(zip(self._descriptor_columns, self.descriptor_names, strict=True))
        frame = frame.rename(columns=renames)
        for column in ("parent_0", "parent_1"):
            if column in frame:
                frame[column] = frame[column].fillna(NO_PARENT).astype(np.int64)
        return frame

    def _columns(self, genomes: bool) -> str:
        columns = ["i.id", "i.parent_0", "i.parent_1", "i.operator", "i.birth", "i.batch",
                   "i.fitness", *(f"i.{c}" for c in self._descriptor_columns), "i.status",
                   "i.error"]
        if genomes:
            columns.append("i.genome")
        return ", ".join(columns)

    def individuals(self, genomes: bool = False) -> pd.DataFrame:
        """Every recorded individual, by id."""
        return self._frame(f"SELECT {self._columns(genomes)} FROM individuals i ORDER BY i.id")

    def individual(self, id_: int, genomes: bool = True) -> pd.Series:
        """One individual's row; ``KeyError`` if it was never recorded."""
        frame = self._frame(
            f"SELECT {self._columns(genomes)} FROM individuals i WHERE i.id = ?", (int(id_),)
        )
        if frame.empty:
            raise KeyError(f"individual {id_} is not in {self.path}")
        return frame.iloc[0]

    def ancestry(self, id_: int, genomes: bool = False) -> pd.DataFrame:
        """The individual and all its ancestors (through both parents), with their depth.

        ``depth`` is the number of generations back along the shortest path (0 for the
        individual itself). Shared ancestors appear once.
        """
        self.individual(id_, genomes=False)  # raises KeyError if unknown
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
            SELECT {self._columns(genomes)}, MIN(a.depth) AS depth
            FROM ancestors a JOIN individuals i ON i.id = a.id
            GROUP BY i.id ORDER BY depth, i.id
        """
        return self._frame(sql, (int(id_),))

    def events(self) -> pd.DataFrame:
        """Every membership event, in the order they happened."""
        return pd.read_sql_query(
            "SELECT evaluation, batch, id, event FROM events ORDER BY rowid", self._conn
        )

    def population_at(self, evaluation: int, genomes: bool = False) -> pd.DataFrame:
        """The population (or archive) once ``evaluation`` evaluations were done.

        Members entered at or before ``evaluation`` and had not left by then. Adds the
        column ``entered`` (evaluation count when the member entered).
        """
        enter = ", ".join("?" * len(ENTER_EVENTS))
        leave = ", ".join("?" * len(LEAVE_EVENTS))
        sql = f"""
            SELECT {self._columns(genomes)}, e.entered
            FROM (SELECT id, MAX(evaluation) AS entered FROM events
                  WHERE event IN ({enter}) AND evaluation <= ? GROUP BY id) e
            JOIN individuals i ON i.id = e.id
            WHERE NOT EXISTS (
                SELECT 1 FROM events l
                WHERE l.id = e.id AND l.event IN ({leave})
                  AND l.evaluation <= ? AND l.evaluation >= e.entered)
            ORDER BY i.id
        """
        params = (*ENTER_EVENTS, int(evaluation), *LEAVE_EVENTS, int(evaluation))
        return self._frame(sql, params)

    @property
    def evaluations(self) -> int:
        """Evaluations recorded (the largest event evaluation count, 0 when empty)."""
        value = self._conn.execute("SELECT MAX(evaluation) FROM events").fetchone()[0]
        return 0 if value is None else int(value)

    def final_population(self, genomes: bool = False) -> pd.DataFrame:
        """The population at the last recorded batch."""
        return self.population_at(self.evaluations, genomes=genomes)

    def __len__(self) -> int:
        return int(self._conn.execute("SELECT COUNT(*) FROM individuals").fetchone()[0])

    def __repr__(self) -> str:
        return f"LineageStore({str(self.path)!r})"
