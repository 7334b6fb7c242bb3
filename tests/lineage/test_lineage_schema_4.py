"""Schema 4: the descriptor columns take the task's descriptor names (issue 29, item 3).

The fixture ``data/schema-3`` was written by the schema-3 code (``data/make_schema_3.py``,
run before the schema changed), whose descriptor columns were ``descriptor_0`` ...: a GA
run on the sphere with genomes, checkpointed after batch 2 and stopped after batch 3, and
its individuals and events as that code read them.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.lineage import LineageStore
from qdmod.lineage.schema import SCHEMA_VERSION

DATA = Path(__file__).parent / "data" / "schema-3"
PARAMS = {"init_size": 10, "batch_size": 10}


class ModuleCountSphere(qdmod.tasks.Sphere):
    """A sphere whose descriptors carry the robot task's names."""

    name = "module-count-sphere"

    def __init__(self, names: tuple[str, ...] = ("rect_modules", "servo_modules")) -> None:
        super().__init__(dim=3)
        space = self.descriptor_space
        self.descriptor_space = qdmod.DescriptorSpace(names, space.lower, space.upper,
                                                      space.resolution)


class SchemaWatchingSphere(qdmod.tasks.Sphere):
    """A sphere that, at each evaluation, reads the run's lineage file as ``sqlite3`` would."""

    name = "schema-watching-sphere"

    def __init__(self, path: Path) -> None:
        super().__init__(dim=3)
        self.path = path
        self.seen: list[tuple[bool, list[str], int | None]] = []

    def evaluate(self, genomes: np.ndarray) -> qdmod.Evaluations:
        exists = self.path.is_file()
        columns: list[str] = []
        rows = None
        if exists:
            db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True)
            try:
                columns = [r[1] for r in db.execute("PRAGMA table_info(individuals)")]
                rows = db.execute("SELECT COUNT(*) FROM individuals").fetchone()[0]
            finally:
                db.close()
        self.seen.append((exists, columns, rows))
        return super().evaluate(genomes)


def columns_of(path: Path) -> list[str]:
    db = sqlite3.connect(path)
    try:
        return [row[1] for row in db.execute("PRAGMA table_info(individuals)")]
    finally:
        db.close()


def test_the_sql_columns_are_the_tasks_descriptor_names(tmp_path: Path) -> None:
    result = qdmod.Optimizer("ga", ModuleCountSphere(), seed=1, run_dir=tmp_path / "run",
                             strategy_params=PARAMS).run(30)
    path = tmp_path / "run" / "lineage.sqlite"
    result.lineage.close()
    assert columns_of(path) == ["id", "parent_0", "parent_1", "operator", "birth", "batch",
                                "fitness", "rect_modules", "servo_modules", "status", "error"]
    db = sqlite3.connect(path)
    rows = db.execute("SELECT id, rect_modules, servo_modules FROM individuals "
                      "ORDER BY id").fetchall()
    version = db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0]
    db.close()
    assert json.loads(version) == SCHEMA_VERSION == 4
    frame = result.lineage.individuals()
    assert [r[0] for r in rows] == frame["id"].tolist()
    np.testing.assert_array_equal([r[1] for r in rows], frame["rect_modules"])
    np.testing.assert_array_equal([r[2] for r in rows], frame["servo_modules"])
    # One name in SQL, the lineage's DataFrames, the population and population.csv.
    assert {"rect_modules", "servo_modules"} <= set(result.population.columns)
    assert {"rect_modules", "servo_modules"} <= set(result.lineage.ancestry(25).columns)
    assert {"rect_modules", "servo_modules"} <= set(result.lineage.final_population().columns)


def test_descriptor_names_that_need_quoting_work_in_sql(tmp_path: Path) -> None:
    names = ('rect "modules"', "servo modules")
    result = qdmod.Optimizer("ga", ModuleCountSphere(names), seed=1,
                             lineage=tmp_path / "l.sqlite", strategy_params=PARAMS).run(20)
    frame = result.lineage.individuals()
    assert list(frame.columns[7:9]) == list(names)
    assert len(result.lineage.population_at(20)) == 10
    result.lineage.close()
    assert columns_of(tmp_path / "l.sqlite")[7:9] == list(names)


@pytest.mark.parametrize("names, problem", [
    (("fitness", "y"), "taken by a column"), (("x", "X"), "given twice"),
    (("x", ""), "non-empty"), (("ID", "y"), "taken by a column")])
def test_descriptor_names_that_cannot_name_a_column_are_refused_before_any_file(
        tmp_path: Path, names: tuple[str, ...], problem: str) -> None:
    path = tmp_path / "lineage.sqlite"
    with pytest.raises(ValueError, match=problem):
        LineageStore(path, names)
    assert not path.exists()


def test_the_schema_exists_before_the_first_evaluation(tmp_path: Path) -> None:
    path = tmp_path / "run" / "lineage.sqlite"
    task = SchemaWatchingSphere(path)
    qdmod.Optimizer("ga", task, seed=1, run_dir=tmp_path / "run",
                    strategy_params=PARAMS).run(20)
    first = task.seen[0]
    assert first[0], "no lineage.sqlite while the first batch was evaluated"
    assert first[1][7:9] == ["measure_0", "measure_1"] and first[2] == 0
    assert not (tmp_path / "run" / "lineage.sqlite-journal").exists()


@pytest.fixture()
def old_run(tmp_path: Path) -> Path:
    """A copy of the schema-3 run folder."""
    return shutil.copytree(DATA / "ga-stopped", tmp_path / "run")


def as_written(name: str) -> pd.DataFrame:
    """The fixture's table as the schema-3 code read it."""
    frame = pd.read_csv(DATA / f"ga-stopped-{name}.csv", keep_default_na=False,
                        na_values={"fitness": [""]})
    if "error" in frame:
        frame["error"] = pd.Series([None if v == "" else v for v in frame["error"]],
                                   dtype=object)
    return frame


def assert_reads_as_written(store: LineageStore) -> None:
    individuals = store.individuals(genomes=True)
    written = as_written("individuals")
    assert list(individuals.columns) == list(written.columns)
    for column in written.columns:
        if column in ("fitness", "measure_0", "measure_1"):
            np.testing.assert_array_equal(individuals[column].to_numpy(),
                                          written[column].to_numpy())
        else:
            assert individuals[column].tolist() == written[column].tolist(), column
    pd.testing.assert_frame_equal(store.events().reset_index(drop=True),
                                  as_written("events"), check_dtype=False)


def test_a_schema_3_store_is_read_under_its_old_columns_and_left_as_it_was(
        old_run: Path) -> None:
    path = old_run / "lineage.sqlite"
    before = path.read_bytes()
    with LineageStore(path, readonly=True) as store:
        assert store.meta["schema_version"] == 3
        assert store.verify() == store.batches == 3
        assert_reads_as_written(store)
        last = int(store.individuals()["id"].max())
        assert {"measure_0", "measure_1"} <= set(store.ancestry(last).columns)
        assert len(store.population_at(20)) == 10
    assert path.read_bytes() == before
    assert columns_of(path)[7:9] == ["descriptor_0", "descriptor_1"]


def test_a_schema_3_run_resumes_after_its_columns_are_renamed_in_place(
        old_run: Path, tmp_path: Path) -> None:
    with qdmod.Optimizer.resume(old_run) as opt:  # the checkpoint's checksums still hold
        assert opt.evaluations == 20
        resumed = opt.run(60)
    assert columns_of(old_run / "lineage.sqlite")[7:9] == ["measure_0", "measure_1"]
    with LineageStore(old_run / "lineage.sqlite", readonly=True) as store:
        assert store.meta["schema_version"] == SCHEMA_VERSION
        assert store.verify() == 6
    whole = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=4, run_dir=tmp_path / "w",
                            lineage_genomes=True, strategy_params=PARAMS).run(60)
    pd.testing.assert_frame_equal(resumed.lineage.individuals(genomes=True),
                                  whole.lineage.individuals(genomes=True))
    pd.testing.assert_frame_equal(resumed.lineage.events(), whole.lineage.events())
