"""The Optimizer's bookkeeping: ids, births, batch sizes, failures, ask/tell, seeds."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pandas as pd
import pytest
from ribs.archives import GridArchive

import qdmod

from helpers import FlakySphere, LineTask


class BatchRecorder(qdmod.Callback):
    """Keeps every evaluated batch."""

    def __init__(self) -> None:
        self.batches: list[qdmod.Individuals] = []
        self.started = self.ended = 0

    def on_start(self, optimizer) -> None:
        self.started += 1

    def on_batch(self, optimizer, batch, metrics) -> None:
        self.batches.append(batch)

    def on_end(self, optimizer, result) -> None:
        self.ended += 1


def test_ids_are_unique_and_births_count_evaluations() -> None:
    rec = BatchRecorder()
    opt = qdmod.Optimizer(
        "map-elites", qdmod.tasks.Sphere(dim=6), seed=1, callbacks=[rec],
        strategy_params={"init_size": 50, "batch_size": 20},
    )
    opt.run(210)
    assert (rec.started, rec.ended) == (1, 1)
    sizes = [len(b) for b in rec.batches]
    assert sizes == [50] + [20] * 8
    ids = np.concatenate([b.ids for b in rec.batches])
    assert (ids == np.arange(len(ids))).all()
    births = [set(b.births.tolist()) for b in rec.batches]
    assert births == [{0}] + [{50 + 20 * k} for k in range(8)]
    # Every parent existed before its child.
    for b in rec.batches[1:]:
        assert (b.parents[:, 0] >= 0).all() and (b.parents[:, 0] < b.ids.min()).all()
    assert opt.evaluations == 210 and opt.metrics["evaluations"].iloc[-1] == 210


def test_result_has_a_real_archive_metrics_and_population() -> None:
    result = qdmod.Optimizer("qdsa", qdmod.tasks.Sphere(dim=10), seed=2).run(3000)
    assert isinstance(result.archive, GridArchive)
    assert isinstance(result.metrics, pd.DataFrame) and len(result.metrics) == 11
    for column in ("evaluations", "best_fitness", "mean_fitness", "coverage", "qd_score",
                   "num_elites"):
        assert column in result.metrics
    last = result.metrics.iloc[-1]
    assert last.num_elites == len(result.archive) == len(result.population)
    assert last.qd_score == pytest.approx(result.population["fitness"].sum())
    assert last.best_fitness == result.population["fitness"].max()
    assert last.coverage == pytest.approx(len(result.archive) / 10_000)
    assert {"id", "parent_0", "parent_1", "operator", "birth", "measure_0", "curiosity",
            "genome"} <= set(result.population)
    assert set(result.population["operator"]) <= {"init", "mutation", "crossover"}


@pytest.mark.parametrize("strategy", ["map-elites", "ga"])
def test_the_repr_of_a_result_is_one_short_line(strategy: str) -> None:
    with qdmod.Optimizer(strategy, qdmod.tasks.Arm(dof=4), seed=3,
                         strategy_params={"init_size": 20, "batch_size": 20}) as opt:
        result = opt.run(100)
    last = result.metrics.iloc[-1]
    assert repr(result) == (
        f"Result(strategy={strategy!r}, task='arm', evaluations=100, "
        f"best_fitness={last.best_fitness:.6g}, coverage={last.coverage:.4g})")
    assert "\n" not in repr(result) and len(repr(result)) < 120
    assert str(result) == repr(result)
    empty = dataclasses.replace(result, metrics=result.metrics.iloc[:0], config={})
    assert repr(empty) == ("Result(strategy=None, task=None, evaluations=0, "
                           "best_fitness=nan, coverage=nan)")


def test_map_elites_improves_qd_score_and_best_fitness() -> None:
    for task, evals in ((qdmod.tasks.Sphere(dim=20), 8000), (qdmod.tasks.Arm(dof=8), 8000)):
        result = qdmod.Optimizer("map-elites", task, seed=4).run(evals)
        first, last = result.metrics.iloc[0], result.metrics.iloc[-1]
        assert last.qd_score > 1.5 * first.qd_score, task
        assert last.best_fitness > first.best_fitness, task
        assert last.coverage > 1.5 * first.coverage, task


def test_same_seed_same_run_even_after_other_runs() -> None:
    def run(seed: int) -> qdmod.Result:
        return qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=10), seed=seed).run(2400)

    first = run(7)
    run(8)
    random.seed(123)
    np.random.seed(123)  # noqa: NPY002 - scrambles the legacy global on purpose
    again = run(7)
    pd.testing.assert_frame_equal(
        first.metrics.drop(columns="elapsed_s"), again.metrics.drop(columns="elapsed_s")
    )
    pd.testing.assert_frame_equal(
        first.population.drop(columns="genome"), again.population.drop(columns="genome")
    )
    assert np.array_equal(np.stack(first.population["genome"]),
                          np.stack(again.population["genome"]))
    other = run(8)
    assert not other.metrics["qd_score"].equals(first.metrics["qd_score"])


def test_seed_none_is_recorded_and_repeats_the_run() -> None:
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=None)
    result = opt.run(1200)
    again = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=result.config["seed"])
    assert again.run(1200).metrics["qd_score"].equals(result.metrics["qd_score"])


def test_failing_and_nan_genomes_are_recorded_failed_and_the_run_goes_on() -> None:
    rec = BatchRecorder()
    opt = qdmod.Optimizer(
        "map-elites", FlakySphere(dim=4), seed=3, callbacks=[rec],
        strategy_params={"init_size": 100, "batch_size": 50},
    )
    result = opt.run(1000)
    batches = qdmod.Individuals.concat(rec.batches)
    failed = batches.status == "failed"
    raised = np.char.startswith(batches.errors[failed].astype(str), "RuntimeError")
    nan = np.char.startswith(batches.errors[failed].astype(str), "evaluation returned")
    assert raised.sum() > 10 and nan.sum() > 10 and (raised | nan).all()
    assert "simulated crash" in batches.errors[failed][raised][0]
    assert np.isnan(batches.fitness[failed]).all()
    # The failing genomes are exactly those the task rejects, and none reached the archive.
    g = np.stack(batches.genomes)
    assert np.array_equal(failed, (g[:, 0] > 0.8) | (g[:, 1] > 0.8))
    assert not set(batches.ids[failed]) & set(result.population["id"])
    assert result.metrics["batch_failed"].sum() == failed.sum()
    assert result.metrics["evaluations"].iloc[-1] == 1000


def test_ask_tell_by_hand() -> None:
    task = LineTask()
    opt = qdmod.Optimizer("map-elites", task, seed=1,
                          strategy_params={"init_size": 10, "batch_size": 5})
    batch = opt.ask()
    with pytest.raises(RuntimeError, match="ask\\(\\) called twice"):
        opt.ask()
    ev = task.evaluate(batch.genomes)
    row = opt.tell(ev.fitness, ev.descriptors)
    assert row["evaluations"] == 10
    with pytest.raises(RuntimeError, match="without a pending batch"):
        opt.tell(ev.fitness, ev.descriptors)
    batch = opt.ask()
    with pytest.raises(ValueError, match="3 fitness values for 5 genomes"):
        opt.tell(np.zeros(3), np.zeros((3, 1)))
    opt.tell(np.zeros(5), np.full((5, 1), 2.5), status=np.array(["ok"] * 4 + ["unstable"]))
    assert opt.metrics["batch_failed"].tolist() == [0, 1]


def test_bad_arguments_name_the_problem() -> None:
    task = qdmod.tasks.Sphere(dim=4)
    with pytest.raises(ValueError, match=r"unknown strategy 'cma-me'.*map-elites.*qdsa"):
        qdmod.Optimizer("cma-me", task)
    with pytest.raises(TypeError, match=r"task must be a qdmod\.Task"):
        qdmod.Optimizer("ga", "sphere")
    with pytest.raises(ValueError, match="seed"):
        qdmod.Optimizer("map-elites", task, seed=-1)
    with pytest.raises(ValueError, match="batch_size"):
        qdmod.Optimizer("map-elites", task, strategy_params={"batch_size": 0})
    with pytest.raises(ValueError, match="selection"):
        qdmod.Optimizer(qdmod.strategies.MapElites(selection="best"), task)
    with pytest.raises(ValueError, match="p_crossover"):
        qdmod.Optimizer(qdmod.strategies.MapElites(p_crossover=1.5), task)
    with pytest.raises(ValueError, match="evaluations"):
        qdmod.Optimizer("map-elites", task).run(0)
    with pytest.raises(ValueError, match="workers"):
        qdmod.Optimizer("map-elites", task, workers=0)


def test_run_continues_up_to_a_new_total() -> None:
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=9)
    opt.run(1400)
    opt.run(2000)
    whole = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=9).run(2000)
    assert opt.metrics["qd_score"].equals(whole.metrics["qd_score"])


@pytest.mark.parametrize("strategy", ["map-elites", "nsga2", "ga"])
def test_an_earlier_result_keeps_its_archive_when_the_run_goes_on(strategy: str) -> None:
    opt = qdmod.Optimizer(strategy, qdmod.tasks.Sphere(dim=4), seed=9, lineage=False,
                          strategy_params={"init_size": 50, "batch_size": 50})
    early = opt.run(200)
    elites = early.archive.data(return_type="pandas")
    qd_score = early.archive.stats.qd_score
    assert early.archive is not opt.strategy.archive
    later = opt.run(1000)
    pd.testing.assert_frame_equal(early.archive.data(return_type="pandas"), elites)
    assert early.archive.stats.qd_score == qd_score
    assert later.archive.stats.qd_score != qd_score  # the run did change its archive
    assert later.archive.stats.qd_score == opt.strategy.archive.stats.qd_score


def test_copy_archive_is_independent_and_shares_the_genome_objects() -> None:
    space = qdmod.DescriptorSpace(("x",), (0.0,), (10.0,), (10,))
    archive = space.make_archive((), object, seed=0)
    genomes = qdmod.individuals.object_array([{"g": 1}, {"g": 2}])

    def add(values, fitness, xs, ids) -> None:
        n = len(values)
        archive.add(values, np.array(fitness), np.array(xs)[:, None], id=np.array(ids),
                    parents=np.full((n, 2), -1), birth=np.zeros(n, dtype=np.int64))

    add(genomes, [1.0, 2.0], [0.5, 5.5], [0, 1])
    copied = qdmod.run.result.copy_archive(archive)
    add(qdmod.individuals.object_array([{"g": 3}]), [9.0], [0.5], [2])
    assert type(copied) is type(archive)
    assert sorted(copied.data("id").tolist()) == [0, 1] and len(archive) == 2
    assert copied.stats.qd_score == 3.0 and archive.stats.qd_score == 11.0
    kept = dict(zip(copied.data("id").tolist(), copied.data("solution"), strict=True))
    assert kept[0] is genomes[0] and kept[1] is genomes[1]
    assert np.array_equal(copied.sample_elites(5)["index"], archive.sample_elites(5)["index"])


def test_save_writes_tables_and_config(tmp_path) -> None:
    result = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=6), seed=1).run(1200)
    out = result.save(tmp_path / "run")
    archive = pd.read_csv(out / "archive.csv")
    assert len(archive) == len(result.archive)
    assert pd.read_csv(out / "metrics.csv")["qd_score"].tolist() == pytest.approx(
        result.metrics["qd_score"].tolist()
    )
    genomes = np.load(out / "population_genomes.npy")
    assert genomes.shape == (len(result.population), 6)
    import json

    config = json.loads((out / "config.json").read_text())
    assert config["strategy"] == "map-elites" and config["seed"] == 1
    assert config["task"] == {"name": "sphere", "dim": 6, "resolution": 100, "sigma": 0.5}


def test_coverage_of_reachable_cells_uses_the_tasks_mask() -> None:
    class HalfReachable(LineTask):
        def __init__(self) -> None:
            super().__init__()
            reachable = np.arange(10) < 5  # cells 0..4 only
            self.descriptor_space = qdmod.DescriptorSpace(
                ("x",), (0.0,), (10.0,), (10,), reachable=reachable
            )

    opt = qdmod.Optimizer("map-elites", HalfReachable(), seed=0,
                          strategy_params={"init_size": 2, "batch_size": 1})
    opt.ask()
    row = opt.tell(np.zeros(2), np.array([[0.5], [1.5]]))
    assert row["coverage"] == pytest.approx(0.2)
    assert row["coverage_reachable"] == pytest.approx(0.4)
    with pytest.raises(ValueError, match="reachable has shape"):
        qdmod.DescriptorSpace(("x",), (0.0,), (1.0,), (10,), reachable=np.ones(3, bool))


def test_a_budget_below_the_default_initial_population_shrinks_it_with_a_warning() -> None:
    task = qdmod.tasks.Sphere(dim=3)
    opt = qdmod.Optimizer("map-elites", task, seed=1, lineage=False)   # init_size 1000
    with pytest.warns(UserWarning, match="evaluations=300 is smaller than map-elites's "
                                         "default initial population of 1000"):
        result = opt.run(300)
    assert result.metrics["evaluations"].tolist() == [300]
    assert result.config["strategy_params"]["init_size"] == 300
    # Seeded: the same as asking for an initial population of 300 in the first place.
    same = qdmod.Optimizer("map-elites", task, seed=1, lineage=False,
                           strategy_params={"init_size": 300}).run(300)
    pd.testing.assert_frame_equal(result.population, same.population)
    ga = qdmod.Optimizer("ga", task, seed=1, lineage=False)       # init 200, elitism 10
    with pytest.warns(UserWarning, match="initial population is 5"):
        assert ga.run(5).metrics["evaluations"].iloc[-1] == 5
    assert ga.strategy.elitism == 5


def test_a_budget_below_a_chosen_initial_population_is_an_error_naming_both() -> None:
    task = qdmod.tasks.Sphere(dim=3)
    for opt in (qdmod.Optimizer("nsga2", task, lineage=False,
                                strategy_params={"init_size": 50, "batch_size": 10}),
                qdmod.Optimizer(qdmod.strategies.MapElites(init_size=50), task,
                                lineage=False)):
        with pytest.raises(ValueError, match=r"evaluations=20 is smaller than .*"
                                             r"init_size=50\): give at least 50"):
            opt.run(20)
        assert opt.evaluations == 0
        assert opt.run(60).metrics["evaluations"].iloc[-1] >= 60     # and it still runs


def test_the_progress_bar_never_passes_its_total(capsys) -> None:
    from qdmod.callbacks import ProgressBar

    seen = []

    class Watch(ProgressBar):
        def on_batch(self, optimizer, batch, metrics):
            super().on_batch(optimizer, batch, metrics)
            seen.append((self._bar.n, self._bar.total))

    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=3), lineage=False,
                          strategy_params={"init_size": 100, "batch_size": 100},
                          callbacks=[Watch(total=250)])
    opt.run(250)
    assert seen[-1] == (300, 300) and all(n <= total for n, total in seen)
