"""The tables of a lineage store, schema version 3: one row per individual and per event.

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
    ``descriptor_0`` ... (one per descriptor, named in ``meta.descriptor_names``),
    ``status`` ("ok", "failed" or "unstable") and ``error`` (NULL unless failed).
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

#: 3: a row per individual and per event (2: packed batches with checksums; 1: without).
SCHEMA_VERSION = 3
#: Creates the optional ``evaluation_info`` table (if missing), with the first batch
#: that has info.
CREATE_EVALUATION_INFO = ("CREATE TABLE IF NOT EXISTS evaluation_info "
                          "(id INTEGER PRIMARY KEY, info TEXT NOT NULL)")
#: Event names by membership kind: (entering, leaving).
EVENTS = {"archive": ("inserted", "replaced"), "population": ("survived", "removed")}
#: The statuses an individual can have.
STATUS_CODES = ("ok", "failed", "unstable")


def descriptor_columns(count: int) -> list[str]:
    """The ``individuals`` columns of ``count`` descriptors: ``descriptor_0`` ..."""
    return [f"descriptor_{j}" for j in range(count)]


def individual_columns(count: int) -> list[str]:
    """Every ``individuals`` column, in table order, for ``count`` descriptors."""
    return ["id", "parent_0", "parent_1", "operator", "birth", "batch", "fitness",
            *descriptor_columns(count), "status", "error"]


def create_tables(db: sqlite3.Connection, descriptor_count: int) -> None:
    """Creates the ``batches``, ``individuals``, ``genomes`` and ``events`` tables.

    Not ``meta`` (:func:`create_meta`).

    Inside the caller's transaction. No index beyond the primary keys: every extra
    index costs each written row an insertion, and the queries the store makes are
    served by the primary keys (``ancestry``) or by one scan (``population_at``).
    """
    d_cols = "".join(f", {c} REAL" for c in descriptor_columns(descriptor_count))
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
