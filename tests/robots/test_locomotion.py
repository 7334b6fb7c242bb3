"""The locomotion task through the Optimizer: descriptors, determinism, workers, lineage."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.individuals import object_array
from qdmod.paper import PAPER_TASK_PARAMS, paper_task
from qdmod.robots.encoding import to_json
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.locomotion import Locomotion, module_count_space


def short_task(**kwargs) -> Locomotion:
    return Locomotion("flat", sim_seconds=2.0, warmup_seconds=0.5, **kwargs)


def test_the_repertoire_has_210_reachable_cells_of_400() -> None:
    space = module_count_space()
    assert space.resolution == (20, 20) and space.cells == 400
    assert space.reachable_cells == 210
    archive = space.make_archive((), object)
    # (1 rect, 0 servo) and (1, 19) and (20, 0) are reachable; (20, 1) is not.
    cells = archive.index_of(np.array([[1, 0], [1, 19], [20, 0], [20, 1]]))
    assert space.reachable.reshape(-1)[cells].tolist() == [True, True, True, False]


@pytest.mark.parametrize("strategy", ["map-elites", "nsga2", "ga"])
def test_every_strategy_runs_on_the_robots(strategy, tmp_path) -> None:
    task = paper_task(strategy, sim_seconds=1.0, warmup_seconds=0.25)
    with qdmod.Optimizer(strategy, task, seed=1, run_dir=tmp_path,
                         strategy_params={"init_size": 12, "batch_size": 12}) as opt:
        result = opt.run(36)
    frame = result.lineage.individuals(genomes=True)
    assert len(frame) == 36 and frame["genome"].notna().all()
    genomes = [task.representation.deserialize(g) for g in frame["genome"]]
    counts = np.array([g.counts() for g in genomes])
    realised = frame[["rect_modules", "servo_modules"]].to_numpy()
    ok = (frame["status"] == "ok").to_numpy()
    # Realised counts never exceed the genome's (overlapping modules are not built).
    assert (realised[ok] <= counts[ok]).all() and (realised[ok][:, 0] >= 1).all()
    assert 0 < result.metrics["coverage_reachable"].iloc[-1] <= 1
    assert result.metrics["coverage_reachable"].iloc[-1] > result.metrics["coverage"].iloc[-1]
    assert (result.population["fitness"] >= 0).all()
    assert task.representation.p_morph == PAPER_TASK_PARAMS[strategy]["p_morph"]


def test_same_genome_same_fitness_in_process_and_in_workers() -> None:
    task = short_task()
    rng = np.random.default_rng(7)
    genomes = object_array([task.representation.random_one(rng) for _ in range(6)])
    here = task.evaluate(genomes)
    again = task.evaluate(genomes[::-1])
    with qdmod.evaluation.Evaluator(task, workers=2) as pool:
        there = pool.evaluate(genomes)
    assert np.array_equal(here.fitness, there.fitness, equal_nan=True)
    assert np.array_equal(here.fitness, again.fitness[::-1], equal_nan=True)
    assert np.array_equal(here.descriptors, there.descriptors, equal_nan=True)


def test_seeded_robot_runs_repeat_exactly() -> None:
    def run() -> pd.DataFrame:
        opt = qdmod.Optimizer("map-elites", short_task(), seed=5, lineage=False,
                              strategy_params={"init_size": 10, "batch_size": 5})
        return opt.run(20).metrics.drop(columns="elapsed_s")

    pd.testing.assert_frame_equal(run(), run())


def test_evaluate_one_robot_from_json_and_the_walker_walks() -> None:
    result = qdmod.robots.evaluate(to_json(two_servo_walker()))
    assert result.status == "ok" and result.descriptors == (3, 2)
    assert result.fitness > 0.3
    with pytest.raises(qdmod.robots.encoding.MorphologyError):
        qdmod.robots.evaluate('{"format": "qdmod.morphology", "version": 9}')


def test_non_morphology_genomes_fail_cleanly_and_bad_parameters_are_named() -> None:
    task = short_task()
    out = task.evaluate(object_array(["not a robot", two_servo_walker()]))
    assert out.status.tolist() == ["failed", "ok"]
    assert "not a Morphology" in out.errors[0]
    with pytest.raises(ValueError, match="sim_seconds"):
        Locomotion(sim_seconds=float("nan"))
    with pytest.raises(ValueError, match="terrain"):
        Locomotion("lava")
    with pytest.raises(ValueError, match="p_morph"):
        Locomotion(p_morph=2.0)


def test_task_config_rebuilds_the_task() -> None:
    task = Locomotion("ripple", sim_seconds=3.0, p_morph=0.4, sigma=0.005)
    again = Locomotion.from_config(task.config())
    assert again.config() == task.config()
    assert again.representation.config() == task.representation.config()
