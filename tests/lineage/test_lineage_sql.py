"""The store read with plain SQL: the queries of docs/stepping-stones.md, run as written.

Each ``sql`` block of the page runs on a real run's ``lineage.sqlite`` through a plain
``sqlite3`` connection (as the ``sqlite3`` shell would) and must give what the Python
API gives; a reader leaves no file behind; a running run's rows are there to count.
"""

from __future__ import annotations

import re
import sqlite3
import time
from pathlib import Path

import pytest

import qdmod
from qdmod.lineage import LineageStore
from qdmod.robots.surrogate import SurrogateLocomotion

PAGE = Path(__file__).parents[2] / "docs" / "stepping-stones.md"
SQL_BLOCK = re.compile(r"```sql\n(.*?)```", re.DOTALL)


def queries() -> list[str]:
    blocks = SQL_BLOCK.findall(PAGE.read_text())
    assert len(blocks) == 3, "the page's three stepping-stone queries"
    return blocks


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished MAP-Elites run on the robot surrogate (same genomes and descriptors)."""
    folder = tmp_path_factory.mktemp("sql") / "run"
    with qdmod.Optimizer("map-elites", SurrogateLocomotion(), seed=3, run_dir=folder,
                         strategy_params={"init_size": 100, "batch_size": 50}) as opt:
        opt.run(1500)
    return folder


def select(path: Path, sql: str) -> list[tuple]:
    db = sqlite3.connect(path)  # a plain connection, as any SQL client opens it
    try:
        return db.execute(sql).fetchall()
    finally:
        db.close()


def test_the_documented_queries_answer_as_the_python_api(run: Path) -> None:
    path = run / "lineage.sqlite"
    files = sorted(p.name for p in run.iterdir())
    ancestry_sql, population_sql, cells_sql = queries()
    with LineageStore(path, readonly=True) as store:
        individuals = store.individuals()
        best = int(individuals.sort_values("fitness", ascending=False)["id"].iloc[0])
        ancestry = store.ancestry(best)
        population = store.population_at(1000)
    assert select(path, "select count(*) from individuals") == [(1500,)]
    rows = select(path, ancestry_sql)
    assert [r[0] for r in rows] == sorted(ancestry["id"].tolist()) and len(rows) > 1
    assert [r[5] for r in rows] == ancestry.sort_values("id")["fitness"].tolist()
    rows = select(path, population_sql)
    assert [(r[0], r[2]) for r in rows] == list(zip(population["id"], population["entered"],
                                                    strict=True))
    rows = select(path, cells_sql)
    ancestors = ancestry[ancestry["id"] != best]
    cells = ancestors.groupby(["rect_modules", "servo_modules"])["fitness"].agg(["size", "max"])
    assert [(r[0], r[1], r[2], r[3]) for r in rows] == [
        (*cell, int(n), best_fitness) for cell, (n, best_fitness) in cells.iterrows()]
    assert sorted(p.name for p in run.iterdir()) == files  # no -wal, no -shm
    assert not any(name.endswith(("-wal", "-shm")) for name in files)


def test_a_running_runs_individuals_can_be_counted_with_sql(tmp_path: Path) -> None:
    with qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=1, run_dir=tmp_path,
                         strategy_params={"init_size": 100, "batch_size": 100}) as opt:
        opt.budget = 10_000
        for _ in range(5):
            opt.step()
        deadline = time.monotonic() + 10  # the writer thread commits within a batch
        while select(tmp_path / "lineage.sqlite", "select count(*) from individuals") \
                != [(500,)] and time.monotonic() < deadline:
            time.sleep(0.01)
        assert select(tmp_path / "lineage.sqlite",
                      "select count(*), max(batch) from individuals") == [(500, 4)]
