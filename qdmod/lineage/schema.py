"""The tables of a lineage store, schema version 4: one row per individual and per event.

``meta(key TEXT PRIMARY KEY, value TEXT)``
    JSON values: ``schema_version``, ``descriptor_names``, ``strategy``, ``membership``
    ("archive" or "population"), ``config`` (the run's configuration), and
    ``meta_sha256``, the SHA-256 of all the others
    (:func:`qdmod.lineage.checksum.meta_checksum`).
``individuals``
    One row per evaluated individual, written with its batch: ``id INTEGER PRIMARY KEY``
    (so a lookup by id, and so :meth:`~qdmod.lineage.LineageStore.ancestry`'s recursive
    query, is an index search), ``parent_0``, ``parent_1`` (ids, NULL for none),
    ``operator``, ``birth``, ``batch``, ``fitness`` (NULL when the evaluation failed),
    one ``REAL`` column per descriptor under the task's own name
    (``rect_modules``, ``servo_modules``; the names of ``meta.descriptor_names``, as
    the run's DataFrames and CSV files name them), ``status`` ("ok", "failed" or
    "unstable") and ``error`` (NULL unless failed). Schema 3 named the descriptor
    columns ``descriptor_0`` ...: such a store is read as it is and migrated when
    opened for writing (:func:`rename_descriptor_columns`).
``genomes``
    ``(id INTEGER PRIMARY KEY, genome BLOB)``: the genome of each individual whose
    genome is stored, its text (as the task's representation serialises it)
    zlib-compressed (:func:`qdmod.lineage.genomes.genome_text`). A table of its own, so
    that the ``individuals`` rows stay small (about 60 bytes against 400 with a robot's
    genome), and scans and ancestry walks read eight times fewer pages.
``events``
    One row per membership change: ``(evaluation, batch, id, event)``, where ``event``
    is "inserted" into / "replaced" in an archive, or "survived" into / "removed" from a
    population, once ``evaluation`` evaluations were done.
``batches``
    One row per batch: ``batch INTEGER PRIMARY KEY``, ``evaluation`` (evaluations done
    once it was told), ``size`` (its individuals), ``events`` (its membership events),
    ``first_id`` and ``last_id`` (its smallest and largest ids), ``genomes_sha256``
    (of its compressed genomes; NULL without genomes), ``checksum``
    (:meth:`qdmod.lineage.batch_rows.BatchRows.checksum`, chained to the batch
    before) and ``legacy_checksum`` (the checksum a store of schema 2 had for the
    batch before it was migrated, NULL otherwise).
``evaluation_info``
    ``(id INTEGER PRIMARY KEY, info TEXT NOT NULL)``: the per-evaluation information a
    task returned (:attr:`qdmod.task.Evaluations.info`), one JSON object per individual
    whose batch had some: ``{"name": value, ...}``, a float for an ``(n,)`` column, a
    list of floats for an ``(n, k)`` one, NaN as ``null``, infinities as ``9e999`` and
    ``-9e999`` (:func:`qdmod.lineage.batch_rows.info_texts`). Optional: it is created, in the
    transaction of the first batch with info, only by a run whose task returns info
    (:data:`CREATE_EVALUATION_INFO`), so a store without info is exactly what it was
    before (its tables, rows and checksums), and a store of an earlier qdmod (schema 3
    without the table) opens, resumes and takes batches with info with no migration
    and no new schema version: a reader that finds no table reads no info. A batch's
    info is in its checksum (and only then: a batch without info keeps the checksum it
    always had), so removed or changed info rows break the chain as other rows do.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Sequence

#: 4: descriptor columns named by the task's descriptor names (3: ``descriptor_0`` ...,
#: a row per individual and per event; 2: packed batches with checksums; 1: without).
SCHEMA_VERSION = 4
#: The last schema whose descriptor columns are ``descriptor_0`` ...
NUMBERED_DESCRIPTORS_SCHEMA = 3
#: The fixed columns of ``individuals`` and the columns the store's DataFrames add
#: (``genome``, ``entered``, ``depth``, ``info``): no descriptor may take one of these
#: names (compared case-insensitively, as SQLite compares column names).
RESERVED_NAMES = ("id", "parent_0", "parent_1", "operator", "birth", "batch", "fitness",
                  "status", "error", "genome", "entered", "depth", "info")
#: Creates the optional ``evaluation_info`` table (if missing), with the first batch
#: that has info.
CREATE_EVALUATION_INFO = ("CREATE TABLE IF NOT EXISTS evaluation_info "
                          "(id INTEGER PRIMARY KEY, info TEXT NOT NULL)")
#: Event names by membership kind: (entering, leaving).
EVENTS = {"archive": ("inserted", "replaced"), "population": ("survived", "removed")}
#: The statuses an individual can have.
STATUS_CODES = ("ok", "failed", "unstable")


def check_descriptor_names(names: Sequence[str]) -> list[str]:
    """``names`` as a list, checked to be usable as column names of every table.

    Raises
    ------
    ValueError
        Naming the descriptor that is empty, not a str, holds a NUL character, repeats
        another (case-insensitively) or takes the name of a fixed column
        (:data:`RESERVED_NAMES`).
    """
    checked: list[str] = []
    seen: set[str] = set()
    for j, name in enumerate(names):
        if not isinstance(name, str) or not name or "\0" in name:
            raise ValueError(f"descriptor name {j} must be a non-empty str without NUL "
                             f"characters, got {name!r}")
        if name.lower() in RESERVED_NAMES:
            raise ValueError(f"descriptor name {name!r} is taken by a column of every "
                             f"qdmod table ({', '.join(RESERVED_NAMES)}): rename the "
                             f"descriptor")
        if name.lower() in seen:
            raise ValueError(f"descriptor name {name!r} is given twice (names are compared "
                             f"case-insensitively, as SQL does)")
        seen.add(name.lower())
        checked.append(name)
    return checked


def quoted(name: str) -> str:
    """``name`` as an SQL identifier: in double quotes, any double quote doubled."""
    return '"' + name.replace('"', '""') + '"'


def numbered_columns(count: int) -> list[str]:
    """The descriptor columns of a schema-3 store: ``descriptor_0`` ..."""
    return [f"descriptor_{j}" for j in range(count)]


def individual_columns(descriptor_columns: Sequence[str]) -> list[str]:
    """Every ``individuals`` column, in table order, given its descriptor columns."""
    return ["id", "parent_0", "parent_1", "operator", "birth", "batch", "fitness",
            *descriptor_columns, "status", "error"]


def rename_descriptor_columns(db: sqlite3.Connection, names: Sequence[str]) -> None:
    """Renames a schema-3 store's ``descriptor_0`` ... columns to ``names`` (schema 4).

    Inside the caller's transaction; the values, their order and so every batch's
    checksum are unchanged (a checksum covers values, not column names), and the
    caller records the new ``schema_version`` in ``meta``.
    """
    for old, new in zip(numbered_columns(len(names)), names, strict=True):
        if old != new:
            db.execute(f"ALTER TABLE individuals RENAME COLUMN {quoted(old)} TO {quoted(new)}")


def create_tables(db: sqlite3.Connection, descriptor_names: Sequence[str]) -> None:
    """Creates the ``batches``, ``individuals``, ``genomes`` and ``events`` tables.

    Not ``meta`` (:func:`create_meta`). The descriptor columns take
    ``descriptor_names`` (checked by :func:`check_descriptor_names`).

    Inside the caller's transaction. No index beyond the primary keys: every extra
    index costs each written row an insertion, and the queries the store makes are
    served by the primary keys (``ancestry``) or by one scan (``population_at``).
    """
    d_cols = "".join(f", {quoted(c)} REAL" for c in check_descriptor_names(descriptor_names))
    db.execute("CREATE TABLE batches (batch INTEGER PRIMARY KEY, evaluation INTEGER NOT "
               "NULL, size INTEGER NOT NULL, events INTEGER NOT NULL, first_id INTEGER, "
               "last_id INTEGER, genomes_sha256 TEXT, checksum TEXT NOT NULL, "
               "legacy_checksum TEXT)")
    db.execute(f"CREATE TABLE individuals (id INTEGER PRIMARY KEY, parent_0 INTEGER, "
               f"parent_1 INTEGER, operator TEXT, birth INTEGER, batch INTEGER, "
               f"fitness REAL{d_cols}, status TEXT, error TEXT)")
    db.execute("CREATE TABLE genomes (id INTEGER PRIMARY KEY, genome BLOB NOT NULL)")
    db.execute("CREATE TABLE events (evaluation INTEGER, batch INTEGER, id INTEGER, "
               "event TEXT)")


def create_meta(db: sqlite3.Connection, descriptor_names: list[str]) -> None:
    """Creates the ``meta`` table with the schema version and the descriptor names."""
    db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
    db.executemany("INSERT INTO meta VALUES (?, ?)",
                   [("schema_version", json.dumps(SCHEMA_VERSION)),
                    ("descriptor_names", json.dumps(descriptor_names))])
