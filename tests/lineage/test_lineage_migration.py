"""Stores of schema 1 and 2 (a packed row per batch) are read, resumed and migrated to 3.

The fixture ``data/schema-2`` was written by the schema-2 code (``data/make_schema_2.py``,
run before the schema changed): a GA run with genomes, checkpointed after batch 4 and
stopped after batch 5, and its individuals and events as that code read them.
"""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.lineage import LineageError, LineageStore
from qdmod.lineage.schema import SCHEMA_VERSION
from qdmod.lineage.store import META_CHECKSUM

DATA = Path(__file__).parent / "data" / "schema-2"
PARAMS = {"init_size": 20, "batch_size": 20}


@pytest.fixture()
def old_run(tmp_path: Path) -> Path:
    """A copy of the schema-2 run folder."""
    return shutil.copytree(DATA / "ga-stopped", tmp_path / "run")


def as_written(name: str) -> pd.DataFrame:
    """The fixture's table as the schema-2 code read it, in today's column types."""
    frame = pd.read_csv(DATA / f"ga-stopped-{name}.csv", keep_default_na=False,
                        na_values={"fitness": [""]})
    if "error" in frame:
        frame["error"] = pd.Series([None if v == "" or v != v else v for v in frame["error"]],
                                   dtype=object)
    return frame


def assert_reads_as_written(store: LineageStore) -> None:
    individuals = store.individuals(genomes=True)
    written = as_written("individuals")
    assert list(individuals.columns) == list(written.columns)
    for column in written.columns:
        if column in ("fitness", "measure_0", "measure_1"):
            np.testing.assert_array_equal(individuals[column].to_numpy(),
                                          written[column].to_numpy())  # bit for bit
        else:
            assert individuals[column].tolist() == written[column].tolist(), column
    events = store.events()
    pd.testing.assert_frame_equal(events.reset_index(drop=True), as_written("events"),
                                  check_dtype=False)


def test_a_schema_2_store_is_read_as_written_and_left_as_it_was(old_run: Path) -> None:
    path = old_run / "lineage.sqlite"
    before = path.read_bytes()
    store = LineageStore(path, readonly=True)
    assert store.meta["schema_version"] == SCHEMA_VERSION  # the migrated copy in memory
    assert store.verify() == store.batches == 5
    assert_reads_as_written(store)
    assert set(store.ancestry(int(store.individuals()["id"].max()))["id"]) > {99}
    store.close()
    assert path.read_bytes() == before
    assert sorted(p.name for p in old_run.iterdir()) == sorted(
        p.name for p in (DATA / "ga-stopped").iterdir())


def test_a_schema_2_run_resumes_after_migrating_its_store_in_place(old_run: Path,
                                                                   tmp_path: Path) -> None:
    with qdmod.Optimizer.resume(old_run) as opt:  # the checkpoint knows the old checksum
        assert opt.evaluations == 80  # batch 4 (after the checkpoint) is redone
        resumed = opt.run(200)
    whole = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=4, run_dir=tmp_path / "w",
                            lineage_genomes=True, strategy_params=PARAMS).run(200)
    pd.testing.assert_frame_equal(resumed.lineage.individuals(genomes=True),
                                  whole.lineage.individuals(genomes=True))
    pd.testing.assert_frame_equal(resumed.lineage.events(), whole.lineage.events())
    store = LineageStore(old_run / "lineage.sqlite", readonly=True)
    assert store.meta["schema_version"] == SCHEMA_VERSION and store.verify() == 10
    db = sqlite3.connect(old_run / "lineage.sqlite")
    legacy = [row[0] is not None for row in db.execute(
        "SELECT legacy_checksum FROM batches ORDER BY batch")]
    db.close()
    assert legacy == [True] * 4 + [False] * 6  # the migrated batches keep their old one


def to_schema_1(path: Path) -> None:
    """The store as qdmod 0.1 wrote it: no checksum column, no meta checksum."""
    db = sqlite3.connect(path)
    with db:
        db.execute("ALTER TABLE batches DROP COLUMN checksum")
        db.execute("DELETE FROM meta WHERE key = ?", (META_CHECKSUM,))
        db.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    db.close()


def test_a_schema_1_store_is_read_and_migrated_when_opened_for_writing(old_run) -> None:
    path = old_run / "lineage.sqlite"
    to_schema_1(path)
    with LineageStore(path, readonly=True) as store:
        assert_reads_as_written(store)
    with LineageStore(path) as store:  # in place
        assert store.meta["schema_version"] == SCHEMA_VERSION
    db = sqlite3.connect(path)
    tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = "
                                           "'table'")}
    count = db.execute("SELECT COUNT(*) FROM individuals").fetchone()[0]
    db.close()
    assert tables == {"meta", "batches", "individuals", "genomes", "events"} and count == 100
    with LineageStore(path, readonly=True) as store:
        assert_reads_as_written(store)
        assert store.verify() == 5


def flip_a_packed_fitness(path: Path) -> None:
    db = sqlite3.connect(path)
    (blob,) = db.execute("SELECT fitness FROM batches WHERE batch = 3").fetchone()
    changed = bytearray(blob)
    changed[5] ^= 0x10
    with db:
        db.execute("UPDATE batches SET fitness = ? WHERE batch = 3", (bytes(changed),))
    db.close()


@pytest.mark.parametrize("readonly", [True, False])
def test_a_changed_schema_2_batch_is_an_error_and_nothing_is_migrated(old_run,
                                                                     readonly) -> None:
    path = old_run / "lineage.sqlite"
    flip_a_packed_fitness(path)
    before = path.read_bytes()
    with pytest.raises(LineageError, match=r"batch 3 of lineage store .*lineage\.sqlite does "
                                           r"not match its checksum.*restore it from a copy"):
        LineageStore(path, readonly=readonly)
    db = sqlite3.connect(path)
    version = db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0]
    db.close()
    assert version == "2"
    if readonly:
        assert path.read_bytes() == before
