"""A run folder's tables: one name per descriptor, empty cells for no parent (issue 29,
item 3), and ``load_run(...).grid_archive()``, a real GridArchive again (item 4)."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from ribs.archives import GridArchive

import qdmod
from qdmod.analysis import archive_table, load_run, load_runs
from qdmod.run.manifest import save_files

PARAMS = {"init_size": 10, "batch_size": 10}


class ModuleCountSphere(qdmod.tasks.Sphere):
    """A sphere whose descriptors carry the robot task's names."""

    name = "module-count-sphere"

    def __init__(self) -> None:
        super().__init__(dim=3)
        space = self.descriptor_space
        self.descriptor_space = qdmod.DescriptorSpace(("rect_modules", "servo_modules"),
                                                      space.lower, space.upper,
                                                      space.resolution)


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def saved(tmp_path: Path, strategy: str, task: qdmod.Task, evaluations: int = 40
          ) -> tuple[qdmod.Result, Path]:
    out = tmp_path / strategy
    result = qdmod.Optimizer(strategy, task, seed=3, run_dir=out,
                             strategy_params=PARAMS).run(evaluations)
    result.save(out)
    return result, out


@pytest.mark.parametrize("strategy", ["ga", "map-elites"])
def test_archive_and_population_csv_use_the_tasks_names_and_empty_cells(
        tmp_path: Path, strategy: str) -> None:
    _, out = saved(tmp_path, strategy, ModuleCountSphere())
    for name in ("archive.csv", "population.csv"):
        table = rows(out / name)
        columns = list(table[0])
        assert {"rect_modules", "servo_modules", "parent_0", "parent_1"} <= set(columns)
        assert not [c for c in columns if c.startswith(("measures_", "parents_",
                                                          "descriptor_"))], name
        parents = [row[c] for row in table for c in ("parent_0", "parent_1")]
        assert "" in parents and "-1" not in parents, name  # init rows have none
        assert all(p == "" or p.isdigit() for p in parents), name


def test_the_sphere_keeps_its_own_measure_names(tmp_path: Path) -> None:
    _, out = saved(tmp_path, "ga", qdmod.tasks.Sphere(dim=3))
    assert {"measure_0", "measure_1"} <= set(rows(out / "archive.csv")[0])


def to_old_format(out: Path) -> None:
    """Rewrites the folder's CSV files as earlier qdmod versions wrote them (manifest too)."""
    archive = pd.read_csv(out / "archive.csv").rename(columns={
        "rect_modules": "measures_0", "servo_modules": "measures_1",
        "parent_0": "parents_0", "parent_1": "parents_1"})
    population = pd.read_csv(out / "population.csv")
    for frame, columns in ((archive, ("parents_0", "parents_1")),
                           (population, ("parent_0", "parent_1"))):
        for column in columns:
            frame[column] = frame[column].fillna(-1).astype(np.int64)
    save_files(out, {"archive.csv": lambda p: archive.to_csv(p, index=False),
                     "population.csv": lambda p: population.to_csv(p, index=False)})


def test_load_run_reads_the_old_names_and_minus_one_as_today(tmp_path: Path) -> None:
    _, out = saved(tmp_path, "ga", ModuleCountSphere())
    new = load_run(out)
    copy = tmp_path / "old"
    shutil.copytree(out, copy)
    to_old_format(copy)
    assert "measures_0" in rows(copy / "archive.csv")[0]
    old = load_run(copy)
    for table in ("archive", "population"):
        pd.testing.assert_frame_equal(getattr(old, table), getattr(new, table))
    assert str(new.population["parent_0"].dtype) == "Int64"
    assert new.population["parent_1"].isna().any()
    space = ModuleCountSphere().descriptor_space
    first = archive_table(load_runs([out]), space)
    second = archive_table(load_runs([copy]), space)
    pd.testing.assert_frame_equal(first.drop(columns="run"), second.drop(columns="run"))


def assert_same_archive(rebuilt: GridArchive, original: GridArchive,
                        serialize=repr) -> None:
    assert isinstance(rebuilt, GridArchive)
    a = original.data(return_type="pandas").sort_values("index").reset_index(drop=True)
    b = rebuilt.data(return_type="pandas").sort_values("index").reset_index(drop=True)
    assert list(a.columns) == list(b.columns)
    for column in a.columns:
        if column == "solution":
            assert [serialize(g) for g in a[column]] == [serialize(g) for g in b[column]]
        else:
            np.testing.assert_array_equal(a[column].to_numpy(), b[column].to_numpy(), column)
    assert rebuilt.stats.qd_score == pytest.approx(original.stats.qd_score)
    assert rebuilt.stats.coverage == original.stats.coverage


@pytest.mark.parametrize("strategy", ["map-elites", "ga", "nsga2"])
def test_grid_archive_rebuilds_the_results_archive(tmp_path: Path, strategy: str) -> None:
    result, out = saved(tmp_path, strategy, qdmod.tasks.Sphere(dim=3))
    assert_same_archive(load_run(out).grid_archive(), result.archive)


def test_grid_archive_rebuilds_robot_morphologies(tmp_path: Path) -> None:
    task = qdmod.tasks.make("surrogate-locomotion")
    result, out = saved(tmp_path, "map-elites", task, evaluations=30)
    run = load_run(out)
    rebuilt = run.grid_archive()
    assert rebuilt.solution_dim == () and rebuilt.dtypes["solution"] == np.dtype(object)
    assert_same_archive(rebuilt, result.archive, task.representation.serialize)
    assert {"rect_modules", "servo_modules"} <= set(run.archive.columns)


def test_grid_archive_of_a_run_without_archive_csv_says_so(tmp_path: Path) -> None:
    _, out = saved(tmp_path, "ga", qdmod.tasks.Sphere(dim=3), evaluations=10)
    run = load_run(out)
    run.archive = None
    with pytest.raises(FileNotFoundError, match=r"no archive\.csv"):
        run.grid_archive()


@pytest.mark.parametrize("strategy", ["ga", "nsga2"])
def test_population_strategies_keep_an_all_time_archive_beside_the_population(
        tmp_path: Path, strategy: str) -> None:
    task = qdmod.tasks.Sphere(dim=3)
    opt = qdmod.Optimizer(strategy, task, seed=5, lineage=tmp_path / "l.sqlite",
                          strategy_params=PARAMS)
    cells = []
    for _ in range(8):
        opt.step()
        cells.append(len(opt.strategy.all_time_archive))
    result = opt.result()
    assert result.population_archive is result.archive
    everything = result.all_time_archive
    assert everything is not None and everything is not result.archive
    assert cells == sorted(cells)  # never loses a cell
    # Every evaluated individual, best per cell: what one archive fed them all holds.
    told = result.lineage.individuals().query("status == 'ok'")
    names = list(task.descriptor_space.names)
    expected = task.descriptor_space.make_archive(1, np.float64)
    expected.add(np.zeros((len(told), 1)), told["fitness"].to_numpy(),
                 told[names].to_numpy(), id=told["id"].to_numpy(),
                 parents=told[["parent_0", "parent_1"]].to_numpy(),
                 birth=told["birth"].to_numpy())
    got = everything.data(["index", "objective", "id"])
    want = expected.data(["index", "objective", "id"])
    order, want_order = np.argsort(got["index"]), np.argsort(want["index"])
    for key in ("index", "objective", "id"):
        np.testing.assert_array_equal(got[key][order], want[key][want_order])
    # The population's cells are among them, each at most as good.
    best_all = dict(zip(got["index"].tolist(), got["objective"].tolist(), strict=True))
    population = result.archive.data(["index", "objective"])
    for index, objective in zip(population["index"].tolist(),
                                population["objective"].tolist(), strict=True):
        assert best_all[index] >= objective
    opt.close()


def test_the_all_time_archive_survives_a_checkpoint(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=5, run_dir=out,
                         checkpoint_every=2, strategy_params=PARAMS) as opt:
        opt.run(40)
    with qdmod.Optimizer.resume(out) as opt:
        resumed = opt.run(80)
    whole = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=5, lineage=False,
                            strategy_params=PARAMS).run(80)
    assert resumed.all_time_archive is not None and whole.all_time_archive is not None
    assert_same_archive(resumed.all_time_archive, whole.all_time_archive)
    assert len(whole.all_time_archive) > len(whole.archive)
