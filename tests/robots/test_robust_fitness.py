"""Robust fitness: ``Locomotion(samples=k)`` simulates each robot from k jittered starts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.random_robots import realised_robot
from qdmod.evaluation.evaluator import Evaluator
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.morphology import Morphology
from qdmod.robots.starts import NOMINAL, jittered_starts
from qdmod.task import Evaluations

SHORT = {"sim_seconds": 1.0, "warmup_seconds": 0.5}


@pytest.fixture(scope="module")
def genomes() -> np.ndarray:
    rng = np.random.default_rng(20261224)
    out = np.empty(3, dtype=object)
    out[:] = [realised_robot(rng, n, s) for n, s in ((4, 2), (6, 3), (8, 4))]
    return out


def test_starts_are_drawn_from_the_genome_at_the_jitter(genomes) -> None:
    starts = jittered_starts(genomes[0], 6, jitter=1e-3, heading_jitter=2e-3)
    assert starts[0] == NOMINAL and len(starts) == 6
    for start in starts[1:]:
        assert math.hypot(start.dx, start.dy) == pytest.approx(1e-3, rel=1e-12)
        assert 0 < abs(start.heading) <= 2e-3
    assert jittered_starts(genomes[0], 6, 1e-3, 2e-3) == starts      # a replay: the same
    assert jittered_starts(genomes[1], 6, 1e-3, 2e-3)[1:] != starts[1:]  # another robot
    fresh = jittered_starts(genomes[0], 5, 1e-3, 2e-3, stream="reevaluate")
    assert NOMINAL not in fresh and not set(fresh) & set(starts)     # streams share none


def test_one_sample_is_the_papers_evaluation_and_k_samples_their_median(genomes) -> None:
    one = Locomotion(**SHORT).evaluate(genomes)
    three = Locomotion(**SHORT, samples=3).evaluate(genomes)
    assert one.info is None
    samples = three.info["fitness_samples"]
    assert samples.shape == (3, 3)
    np.testing.assert_array_equal(samples[:, 0], one.fitness)   # sample 0: nominal start
    np.testing.assert_array_equal(three.fitness, np.median(samples, axis=1))
    np.testing.assert_array_equal(three.info["fitness_min"], samples.min(axis=1))
    np.testing.assert_array_equal(three.info["fitness_max"], samples.max(axis=1))
    np.testing.assert_array_equal(three.descriptors, one.descriptors)
    assert (samples[:, 1:] != samples[:, :1]).any()            # the starts do differ
    again = Locomotion(**SHORT, samples=3).evaluate(genomes)
    np.testing.assert_array_equal(again.info["fitness_samples"], samples)


def test_workers_split_by_samples_and_give_the_same_bits(genomes) -> None:
    task = Locomotion(**SHORT, samples=3)
    here = task.evaluate(genomes)
    with Evaluator(task, workers=2) as pool:
        there = pool.evaluate(genomes)
        assert pool.last_chunks > len(genomes)   # more chunks than genomes: samples split
    np.testing.assert_array_equal(there.fitness, here.fitness)
    np.testing.assert_array_equal(there.info["fitness_samples"], here.info["fitness_samples"])


def test_a_robot_unstable_from_one_start_is_unstable(genomes) -> None:
    task = Locomotion(**SHORT, samples=3)
    per_sample = Evaluations(
        fitness=np.array([0.1, np.nan, 0.3, 0.2, 0.2, 0.2, np.nan] + [np.nan] * 2),
        descriptors=np.ones((9, 2)),
        status=np.array(["ok", "unstable", "ok", "ok", "ok", "ok"] + ["failed"] * 3,
                        dtype=object),
        errors=np.array([None, "exploded", None, None, None, None] + ["bad genome"] * 3,
                        dtype=object))
    out = task.combine_samples(genomes, per_sample)
    assert list(out.status) == ["unstable", "ok", "failed"]
    assert out.errors[0] == "from start 1 of 3: exploded" and out.errors[2] == "bad genome"
    assert math.isnan(out.fitness[0]) and out.fitness[1] == 0.2
    assert out.info["fitness_min"][0] == 0.1 and out.info["fitness_max"][0] == 0.3
    assert math.isnan(out.info["fitness_min"][2])


def test_an_invalid_genome_fails_in_every_sample() -> None:
    genomes = np.empty(1, dtype=object)
    genomes[0] = "not a robot"
    out = Locomotion(**SHORT, samples=3).evaluate(genomes)
    assert out.status[0] == "failed" and "not a Morphology" in out.errors[0]


def test_samples_and_jitter_are_recorded_and_restored() -> None:
    task = Locomotion(**SHORT, samples=5, start_jitter=2e-3, heading_jitter=0.0)
    again = Locomotion.from_config(task.config())
    assert (again.samples, again.start_jitter, again.heading_jitter) == (5, 2e-3, 0.0)
    old = {k: v for k, v in task.config().items()
           if k not in ("samples", "start_jitter", "heading_jitter")}
    assert Locomotion.from_config(old).samples == 1   # configs from before: one sample


@pytest.mark.parametrize(("params", "error", "named"), [
    ({"samples": 0}, ValueError, "samples"),
    ({"samples": 2.0}, TypeError, "samples"),
    ({"samples": True}, TypeError, "samples"),
    ({"start_jitter": -1e-3}, ValueError, "start_jitter"),
    ({"start_jitter": float("nan")}, ValueError, "start_jitter"),
    ({"heading_jitter": "1e-3"}, TypeError, "heading_jitter"),
])
def test_bad_samples_or_jitter_name_the_value(params, error, named) -> None:
    with pytest.raises(error, match=named):
        Locomotion(**SHORT, **params)


def test_starts_of_a_morphology_are_those_its_evaluation_uses(genomes) -> None:
    task = Locomotion(**SHORT, samples=3)
    genome: Morphology = genomes[1]
    replayed = [task.simulate(genome, start=s).fitness for s in task.starts(genome)]
    evaluated = task.evaluate(genomes[1:2]).info["fitness_samples"][0]
    np.testing.assert_array_equal(evaluated, replayed)


def test_a_robust_run_records_every_sample_in_its_lineage(tmp_path) -> None:
    import qdmod

    task = Locomotion(**SHORT, samples=3)
    with qdmod.Optimizer("map-elites", task, seed=4, workers=2, run_dir=tmp_path / "run",
                         strategy_params={"batch_size": 6, "init_size": 6}) as opt:
        result = opt.run(evaluations=12)
        info = result.lineage.evaluation_info()
        individuals = result.lineage.individuals().set_index("id")
    assert len(info) == 12 and list(info.index) == sorted(individuals.index)
    samples = np.stack(info["fitness_samples"])
    assert samples.shape == (12, 3)
    ok = individuals["status"] == "ok"
    np.testing.assert_array_equal(individuals.loc[ok, "fitness"],
                                  np.median(samples[ok.to_numpy()], axis=1))
    np.testing.assert_array_equal(info["fitness_min"], np.nanmin(samples, axis=1))


def test_samples_for_a_task_without_them_is_a_clear_error(tmp_path, capsys) -> None:
    from qdmod.cli import main

    assert main(["run", "--task", "sphere", "--dim", "2", "--evaluations", "10",
                 "--samples", "3", "--no-progress", "--out", str(tmp_path / "s")]) == 1
    assert "--samples: task 'sphere' takes no samples" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()         # refused before anything was written
