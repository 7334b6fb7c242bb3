"""Runs seeded with given genomes (the paper's transfer runs) start from exactly them."""

from __future__ import annotations

import numpy as np
import pytest

import qdmod

STRATEGIES = {
    "map-elites": {"init_size": 12, "batch_size": 8},
    "nsga2": {"init_size": 12, "batch_size": 8},
    "ga": {"init_size": 12, "batch_size": 10, "elitism": 2},
}


@pytest.mark.parametrize("strategy", sorted(STRATEGIES))
def test_the_first_batch_is_the_seed_genomes_cycled_to_init_size(strategy: str) -> None:
    task = qdmod.tasks.Sphere(dim=4)
    seeds = np.random.default_rng(3).uniform(-1, 1, size=(12, 4))
    opt = qdmod.Optimizer(strategy, task, seed=0, strategy_params=STRATEGIES[strategy],
                          lineage=False, initial_genomes=seeds)
    first = opt.ask()
    np.testing.assert_array_equal(np.stack(first.genomes), seeds)
    assert (first.parents == -1).all()
    evaluated = task.evaluate(np.stack(first.genomes))
    opt.tell(evaluated.fitness, evaluated.descriptors)
    second = opt.ask()
    assert not any(np.array_equal(g, s) for g in second.genomes for s in seeds)
    assert opt.config["initial_genomes"] == 12


def test_fewer_seeds_than_init_size_are_cycled_in_order() -> None:
    task = qdmod.tasks.Sphere(dim=3)
    seeds = [np.full(3, 0.1), np.full(3, -0.2), np.full(3, 0.3)]
    opt = qdmod.Optimizer("ga", task, seed=0, lineage=False, initial_genomes=seeds,
                          strategy_params={"init_size": 7, "batch_size": 7, "elitism": 1})
    first = np.stack(opt.ask().genomes)
    np.testing.assert_array_equal(first, np.stack([seeds[i % 3] for i in range(7)]))


def test_a_seeded_run_continues_a_finished_population_on_a_new_task() -> None:
    """Transfer: the finished population's genomes evaluate on the new task first."""
    source = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=4), seed=1, lineage=False,
                             strategy_params={"init_size": 10, "batch_size": 10,
                                              "elitism": 2}).run(200)
    genomes = source.population.sort_values("fitness", ascending=False)["genome"].to_list()
    target = qdmod.tasks.Sphere(dim=4, sigma=0.2)
    opt = qdmod.Optimizer("map-elites", target, seed=2, lineage=False,
                          initial_genomes=genomes,
                          strategy_params={"init_size": len(genomes), "batch_size": 10})
    result = opt.run(100)
    expected = target.evaluate(np.stack(genomes))
    assert result.metrics["batch_best_fitness"].iloc[0] == pytest.approx(expected.fitness.max())


def test_an_empty_seed_population_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="at least one genome"):
        qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2), lineage=False, initial_genomes=[])
