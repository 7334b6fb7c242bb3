"""The k starts of a robust fitness in MuJoCo share one compiled model (issue 28, item 2).

A robot's model is compiled at the terrain's nominal start and the robot put at each
start; reusing the model must give the same bits as compiling it again, however the
rows of a batch are split.
"""

from __future__ import annotations

import numpy as np
import pytest

import qdmod
from qdmod.individuals import object_array
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.geometry import realise
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.morphology import Morphology
from qdmod.robots.mujoco_model import compile_model
from qdmod.robots.mujoco_world import MujocoWorld, simulate
from qdmod.robots.operators import MorphologyRepresentation

pytest.importorskip("mujoco")

SHORT = {"sim_seconds": 1.0, "warmup_seconds": 0.25}


def random_robots(n: int, seed: int) -> list[Morphology]:
    rng = np.random.default_rng(seed)
    return [MorphologyRepresentation().random_one(rng) for _ in range(n)]


@pytest.mark.parametrize("terrain", ["flat", "ripple", "wall"])
def test_the_root_is_put_exactly_where_a_model_compiled_at_the_start_begins(
        terrain: str) -> None:
    world = MujocoWorld(terrain)
    task = Locomotion(engine="mujoco", terrain=terrain, samples=4)
    for genome in random_robots(4, 31):
        realisation = realise(genome)
        for start in task.starts(genome):
            built = world.mjcf(realisation, start)
            compiled_there = compile_model(built.xml)
            assert np.array_equal(world.root_qpos(built, realisation, start),
                                  compiled_there.qpos0[:7])


@pytest.mark.parametrize("terrain", ["flat", "ripple"])
def test_a_reused_model_gives_the_bits_of_a_model_compiled_again(terrain: str) -> None:
    task = Locomotion(engine="mujoco", terrain=terrain, samples=3, **SHORT)
    genomes = [two_servo_walker(), *random_robots(3, 32)]
    shared = task.evaluate(object_array(genomes))
    world = task.world
    assert isinstance(world, MujocoWorld)
    for i, genome in enumerate(genomes):
        for j, start in enumerate(task.starts(genome)):
            world.close()  # forget the reused model: this start compiles its own
            again = simulate(world, genome, start=start, **SHORT)
            assert again.fitness == shared.info["fitness_samples"][i, j]  # exactly


def test_the_starts_reuse_one_model_per_robot(monkeypatch: pytest.MonkeyPatch) -> None:
    import qdmod.robots.mujoco_world as mujoco_world

    compiled: list[str] = []

    def counting(xml: str) -> object:
        compiled.append(xml)
        return compile_model(xml)

    monkeypatch.setattr(mujoco_world, "compile_model", counting)
    task = Locomotion(engine="mujoco", samples=3, **SHORT)
    genomes = random_robots(2, 33)
    task.evaluate(object_array(genomes))
    assert len(compiled) == len(genomes)  # one model each, for its 3 starts


def test_split_rows_give_the_bits_of_one_evaluation() -> None:
    task = Locomotion(engine="mujoco", samples=3, **SHORT)
    genomes = random_robots(3, 34)
    whole = task.evaluate(object_array(genomes))
    with qdmod.evaluation.Evaluator(task, workers=2) as pool:  # splits a batch by samples
        split = pool.evaluate(object_array(genomes))
    assert np.array_equal(whole.info["fitness_samples"], split.info["fitness_samples"],
                          equal_nan=True)
    assert np.array_equal(whole.fitness, split.fitness, equal_nan=True)


def test_a_task_with_its_own_simulate_keeps_it_on_mujoco() -> None:
    from qdmod.robots.surrogate import SurrogateLocomotion

    genomes = object_array(random_robots(3, 35))
    robust = SurrogateLocomotion(engine="mujoco", samples=2, **SHORT).evaluate(genomes)
    formula = SurrogateLocomotion(**SHORT).evaluate(genomes)
    assert np.array_equal(robust.fitness, formula.fitness)  # the formula knows no start
