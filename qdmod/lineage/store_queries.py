"""A lineage store's reads: its tables as arrays and pandas frames, and its SQL queries.

:class:`StoreQueries` does the reading behind every query of a
:class:`~qdmod.lineage.LineageStore` (whose methods document them): whole tables read
batch by batch and checked (:func:`~qdmod.lineage.store_checks.checked_batches`), one
individual with its batch checked, and the SQL queries over the rows (a population at
an evaluation count, an individual's ancestry), which check nothing. Every read first
waits for the batches queued for writing. pandas is imported on first use.
"""

from __future__ import annotations

import contextlib
import sqlite3
from collections.abc import Callable, Generator, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.checks import check_int
from qdmod.errors import LineageError, UnknownIndividualError, one_line
from qdmod.individuals import NO_PARENT
from qdmod.lineage import store_checks
from qdmod.lineage.batch_rows import BatchRows
from qdmod.lineage.genomes import genome_text
from qdmod.lineage.schema import EVENTS, individual_columns, quoted
from qdmod.lineage.store_file import ADVICE, StoreFile
from qdmod.lineage.stored_rows import Columns, depths, info_values

if TYPE_CHECKING:
    import pandas as pd  # imported on first use: import qdmod stays cheap

#: The ids SQLite can hold (its INTEGER is int64).
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


class StoreQueries:
    """The reads of one lineage store (see :class:`~qdmod.lineage.LineageStore`).

    Parameters
    ----------
    file : StoreFile
        The store's file.
    flush : callable
        Waits until every queued batch is written; called before every read.
    """

    def __init__(self, file: StoreFile, flush: Callable[[], None]) -> None:
        self.file = file
        self._flush = flush
        self._cache: tuple[tuple[Any, ...], Columns] | None = None

    def clear_cache(self) -> None:
        """Forgets the cached :meth:`columns` (the store was written to)."""
        self._cache = None

    @contextlib.contextmanager
    def reading(self) -> Iterator[sqlite3.Connection]:
        """The connection, once every queued batch is written; SQLite's errors named."""
        self._flush()
        try:
            with self.file.lock:
                yield self.file.conn
        except sqlite3.DatabaseError as exc:
            raise LineageError(f"lineage store {self.file.path} cannot be read: "
                               f"{one_line(exc)}; {ADVICE}") from None

    def checked(self, genomes: bool = False, batches: int | None = None,
                first: int = 0) -> Generator[BatchRows, None, None]:
        """The stored batches, each checked (:func:`~.store_checks.checked_batches`)."""
        return store_checks.checked_batches(self.file, self.reading, genomes, batches, first)

    def copy_to(self, path: str | Path) -> None:
        """A consistent copy of the store at ``path``, a plain rollback-journal file."""
        with self.reading() as db:
            target = sqlite3.connect(Path(path))
            try:
                db.backup(target)
                target.execute("PRAGMA journal_mode=DELETE")
            finally:
                target.close()

    # -- batches and checksums ---------------------------------------------------------

    def batches(self) -> int:
        """The number of batches recorded."""
        with self.reading() as db:
            return int(db.execute("SELECT COUNT(*) FROM batches").fetchone()[0])

    def batch_checksum(self, batch: int) -> str | None:
        """The stored checksum of batch ``batch`` (None: no such batch)."""
        batch = check_int("batch", batch, 0)
        with self.reading() as db:
            row = db.execute("SELECT checksum FROM batches WHERE batch = ?",
                             (batch,)).fetchone()
        return None if row is None else row[0]

    def knows_checksum(self, batch: int, checksum: str) -> bool:
        """Whether ``checksum`` is batch ``batch``'s, now or before a migration."""
        batch = check_int("batch", batch, 0)
        with self.reading() as db:
            row = db.execute("SELECT checksum, legacy_checksum FROM batches WHERE batch = ?",
                             (batch,)).fetchone()
        return row is not None and checksum in row

    def verify(self, batches: int | None = None) -> int:
        """Checks the stored batches' checksums (:func:`~.store_checks.verify`)."""
        if batches is not None:
            batches = check_int("batches", batches, 0)
        return store_checks.verify(self.file, self.reading, batches)

    def evaluations(self) -> int:
        """Evaluations recorded (that of the last batch; 0 when empty)."""
        with self.reading() as db:
            value = db.execute("SELECT MAX(evaluation) FROM batches").fetchone()[0]
        return 0 if value is None else int(value)

    def count(self) -> int:
        """The number of individuals recorded, over all batches."""
        with self.reading() as db:
            value = db.execute("SELECT SUM(size) FROM batches").fetchone()[0]
        return 0 if value is None else int(value)

    # -- tables ------------------------------------------------------------------------

    def columns(self, genomes: bool = False) -> Columns:
        """Every recorded individual and event as arrays, each batch checked; cached."""
        with self.reading() as db:
            key = (db.execute("SELECT COUNT(*), (SELECT checksum FROM batches ORDER BY batch "
                              "DESC LIMIT 1) FROM batches").fetchone(), genomes)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        parts: dict[str, list[np.ndarray]] = {name: [] for name in Columns.__dataclass_fields__}
        for batch in self.checked(genomes=genomes):
            n = len(batch)
            for name in ("ids", "parents", "births", "fitness", "descriptors", "status",
                         "operators", "errors"):
                parts[name].append(getattr(batch, name))
            parts["batches"].append(np.full(n, batch.batch, dtype=np.int64))
            texts = np.full(n, None, dtype=object)
            if batch.genomes is not None:
                texts[:] = [genome_text(blob) for blob in batch.genomes]
            parts["genomes"].append(texts)
            came = len(batch.entered)
            parts["event_ids"].append(np.concatenate([batch.entered, batch.left]))
            parts["event_evaluations"].append(
                np.full(came + len(batch.left), batch.evaluation, dtype=np.int64))
            parts["event_batches"].append(
                np.full(came + len(batch.left), batch.batch, dtype=np.int64))
            parts["event_entered"].append(np.arange(came + len(batch.left)) < came)
        d = len(self.file.descriptor_names)
        empty = {"parents": np.empty((0, 2), np.int64), "descriptors": np.empty((0, d)),
                 "fitness": np.empty(0), "event_entered": np.empty(0, bool),
                 "status": np.empty(0, object), "operators": np.empty(0, object),
                 "errors": np.empty(0, object), "genomes": np.empty(0, object)}
        columns = Columns(**{
            name: np.concatenate(values) if values else empty.get(name, np.empty(0, np.int64))
            for name, values in parts.items()})
        self._cache = (key, columns)
        return columns

    def _frame(self, rows: np.ndarray | slice, columns: Columns, genomes: bool) -> pd.DataFrame:
        import pandas as pd
        frame: dict[str, Any] = {
            "id": columns.ids[rows],
            "parent_0": columns.parents[rows, 0],
            "parent_1": columns.parents[rows, 1],
            "operator": columns.operators[rows],
            "birth": columns.births[rows],
            "batch": columns.batches[rows],
            "fitness": columns.fitness[rows],
        }
        for j, name in enumerate(self.file.descriptor_names):
            frame[name] = columns.descriptors[rows, j]
        frame["status"] = columns.status[rows]
        frame["error"] = columns.errors[rows]
        if genomes:
            frame["genome"] = columns.genomes[rows]
        return pd.DataFrame(frame)

    def individuals(self, genomes: bool = False) -> pd.DataFrame:
        """Every recorded individual, by id, each batch checked."""
        return self._frame(slice(None), self.columns(genomes=genomes), genomes)

    def individual(self, id_: int, genomes: bool = True) -> pd.Series:
        """One individual's row, its batch checked (``KeyError``: never recorded)."""
        import pandas as pd
        id_ = check_int("id_", id_)
        path = self.file.path
        if not INT64_MIN <= id_ <= INT64_MAX:  # no id is; SQLite could not even look
            raise UnknownIndividualError(f"individual {id_} is not in {path}")
        with self.reading() as db:
            found = db.execute("SELECT batch FROM individuals WHERE id = ?", (id_,)).fetchone()
            if found is None:  # in no batch, or its row (or the table's index) was damaged
                found = db.execute("SELECT batch FROM batches WHERE first_id <= ? AND "
                                   "last_id >= ?", (id_, id_)).fetchone()
                if found is None:
                    raise UnknownIndividualError(f"individual {id_} is not in {path}")
        batch = int(found[0]) if isinstance(found[0], int) else -1
        reading = self.checked(genomes=genomes, first=max(batch, 0))
        try:
            found_batches = [next(reading)] if batch >= 0 else []
        except StopIteration:
            found_batches = []
        finally:
            reading.close()
        if not found_batches or found_batches[0].batch != batch:
            raise LineageError(f"individual {id_} of lineage store {path} belongs to no "
                               f"recorded batch: the file was changed after the run wrote "
                               f"it; {ADVICE}")
        checked = found_batches[0]
        rows = np.flatnonzero(checked.ids == id_)
        if not len(rows):  # its batch is intact, and does not hold it
            raise UnknownIndividualError(f"individual {id_} is not in {path}")
        row = int(rows[0])
        series: dict[str, Any] = {
            "id": id_, "parent_0": int(checked.parents[row, 0]),
            "parent_1": int(checked.parents[row, 1]), "operator": checked.operators[row],
            "birth": int(checked.births[row]), "batch": batch,
            "fitness": float(checked.fitness[row]),
            **{name: float(checked.descriptors[row, j])
               for j, name in enumerate(self.file.descriptor_names)},
            "status": checked.status[row], "error": checked.errors[row],
        }
        if genomes:
            series["genome"] = (None if checked.genomes is None
                                else genome_text(checked.genomes[row]))
        text = None if checked.info is None else checked.info[row]
        if text is not None:
            series["info"] = info_values(text)
        return pd.Series(series, name=0)

    def evaluation_info(self) -> pd.DataFrame:
        """Every recorded individual's info, indexed by id, each batch checked."""
        import pandas as pd
        ids: list[int] = []
        records: list[dict[str, Any]] = []
        for batch in self.checked():
            if batch.info is None:
                continue
            for id_, text in zip(batch.ids.tolist(), batch.info, strict=True):
                if text is not None:
                    ids.append(id_)
                    records.append(info_values(text))
        frame = pd.DataFrame.from_records(records, index=pd.Index(ids, dtype=np.int64,
                                                                  name="id"))
        return frame

    def events(self) -> pd.DataFrame:
        """Every membership event, batch by batch (entering before leaving)."""
        import pandas as pd
        columns = self.columns()
        enter, leave = EVENTS[self.file.membership or "archive"]
        return pd.DataFrame({
            "evaluation": columns.event_evaluations,
            "batch": columns.event_batches,
            "id": columns.event_ids,
            "event": np.where(columns.event_entered, enter, leave),
        })

    # -- SQL queries -------------------------------------------------------------------

    def _select(self, sql: str, params: Sequence[Any], genomes: bool,
                extra: Sequence[str] = ()) -> pd.DataFrame:
        """The individuals a query selects, as :meth:`individuals` gives them.

        ``sql`` is a query whose ``{columns}`` placeholder becomes the individuals'
        columns of the table aliased ``i`` (and the genome), followed by the ``extra``
        ones, and whose ``{genomes}`` placeholder (after the ``FROM`` clause that
        joins ``i``) becomes the join of the genomes, when they are asked for.
        """
        import pandas as pd
        stored = self.file.descriptor_columns
        names = [*individual_columns(stored), *(["genome"] if genomes else [])]
        selected = ", ".join(f"{'g' if c == 'genome' else 'i'}.{quoted(c)}" for c in names)
        join = "LEFT JOIN genomes g ON g.id = i.id" if genomes else ""
        with self.reading() as db:
            rows = db.execute(sql.format(columns=selected, genomes=join),
                              tuple(params)).fetchall()
        width = len(names) + len(extra)
        values = list(zip(*rows, strict=True)) if rows else [()] * width
        frame: dict[str, Any] = {}
        for name, column in zip([*names, *extra], values, strict=True):
            if name in ("parent_0", "parent_1"):
                frame[name] = np.array([NO_PARENT if v is None else v for v in column],
                                       dtype=np.int64)
            elif name in ("id", "birth", "batch", *extra):
                frame[name] = np.array(column, dtype=np.int64)
            elif name == "fitness" or name in stored:
                frame[name] = np.array(column, dtype=np.float64)
            elif name == "genome":
                frame[name] = np.array([genome_text(v) for v in column], dtype=object)
            else:
                frame[name] = np.array(column, dtype=object)
        out = pd.DataFrame(frame)
        return out.rename(columns=dict(zip(stored, self.file.descriptor_names, strict=True)))

    def population_at(self, evaluation: int, genomes: bool = False) -> pd.DataFrame:
        """The members once ``evaluation`` evaluations were done, with ``entered``."""
        evaluation = check_int("evaluation", evaluation)
        enter = EVENTS[self.file.membership or "archive"][0]
        sql = """
            SELECT {columns}, e.evaluation
            FROM events e JOIN individuals i ON i.id = e.id {genomes}
            WHERE e.rowid IN (SELECT MAX(rowid) FROM events WHERE evaluation <= ?
                              GROUP BY id)
              AND e.event = ?
            ORDER BY i.id
        """
        return self._select(sql, (evaluation, enter), genomes, extra=["entered"])

    def ancestry(self, id_: int, genomes: bool = False) -> pd.DataFrame:
        """The individual and all its ancestors, with their ``depth``."""
        id_ = check_int("id_", id_)
        if not INT64_MIN <= id_ <= INT64_MAX:
            raise UnknownIndividualError(f"individual {id_} is not in {self.file.path}")
        sql = """
            WITH RECURSIVE ancestors AS (
                SELECT * FROM individuals WHERE id = ?
                UNION SELECT p.* FROM ancestors a JOIN individuals p ON p.id = a.parent_0
                UNION SELECT p.* FROM ancestors a JOIN individuals p ON p.id = a.parent_1
            )
            SELECT {columns} FROM ancestors i {genomes}
        """
        frame = self._select(sql, (id_,), genomes)
        if not (frame["id"] == id_).any():
            raise UnknownIndividualError(f"individual {id_} is not in {self.file.path}")
        depth = depths(id_, frame["id"].to_numpy(), frame["parent_0"].to_numpy(),
                       frame["parent_1"].to_numpy())
        frame["depth"] = depth
        return frame.sort_values(["depth", "id"], kind="stable").reset_index(drop=True)
