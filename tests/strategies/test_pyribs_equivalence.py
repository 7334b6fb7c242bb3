"""Uniform MAP-Elites is pyribs' own MAP-Elites on its sphere example."""

from __future__ import annotations

import numpy as np
from ribs.archives import GridArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler

import qdmod
from qdmod.tasks.sphere import sphere

DIM, BATCH, ITERATIONS, SEEDS = 100, 540, 60, range(6)


def pyribs_scores(seed: int) -> tuple[float, float]:
    bound = DIM / 2 * 5.12
    archive = GridArchive(solution_dim=DIM, dims=(100, 100), ranges=[(-bound, bound)] * 2,
                          seed=seed)
    emitter = GaussianEmitter(archive, sigma=0.5, x0=np.zeros(DIM), batch_size=BATCH,
                              seed=seed + 1000)
    scheduler = Scheduler(archive, [emitter])
    for _ in range(ITERATIONS):
        solutions = scheduler.ask()
        scheduler.tell(*sphere(solutions))
    return float(archive.stats.qd_score), float(archive.stats.coverage)


def qdmod_scores(seed: int) -> tuple[float, float]:
    strategy = qdmod.strategies.MapElites(
        selection="uniform", init_size=BATCH, batch_size=BATCH, p_crossover=0.0
    )
    result = qdmod.Optimizer(strategy, qdmod.tasks.Sphere(dim=DIM), seed=seed).run(
        ITERATIONS * BATCH
    )
    return float(result.archive.stats.qd_score), float(result.archive.stats.coverage)


def test_scores_match_pyribs_within_noise() -> None:
    ours = np.array([qdmod_scores(s) for s in SEEDS])
    theirs = np.array([pyribs_scores(s) for s in SEEDS])
    for column in range(2):
        a, b = ours[:, column], theirs[:, column]
        se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        assert abs(a.mean() - b.mean()) < 4 * se + 0.01 * b.mean(), (a, b)


def test_first_batch_is_the_gaussian_emitters_first_batch_in_distribution() -> None:
    strategy = qdmod.strategies.MapElites(
        selection="uniform", init_size=BATCH, batch_size=BATCH, p_crossover=0.0
    )
    opt = qdmod.Optimizer(strategy, qdmod.tasks.Sphere(dim=DIM), seed=0)
    ours = np.stack(opt.ask().genomes)
    bound = DIM / 2 * 5.12
    archive = GridArchive(solution_dim=DIM, dims=(100, 100), ranges=[(-bound, bound)] * 2)
    theirs = GaussianEmitter(archive, sigma=0.5, x0=np.zeros(DIM), batch_size=BATCH,
                             seed=0).ask()
    assert ours.shape == theirs.shape
    assert abs(ours.mean() - theirs.mean()) < 0.01
    assert abs(ours.std() - theirs.std()) < 0.01
