"""How batches are cut into chunks for a pool or a cluster."""

from __future__ import annotations

import numpy as np

import qdmod
from qdmod.evaluation import Evaluator
from qdmod.evaluation.evaluator import MIN_CHUNK_SECONDS, chunk_count


def test_chunks_are_many_per_worker_until_they_would_be_too_small() -> None:
    assert chunk_count(540, 2, 16, None) == 32  # not measured yet: chunks_per_worker
    assert chunk_count(48, 2, 16, 1.0) == 32  # robots: as many as wanted
    # Cheap genomes: chunks of at least MIN_CHUNK_SECONDS, at least one per worker.
    assert chunk_count(16, 2, 16, MIN_CHUNK_SECONDS / 2) == 8
    assert chunk_count(540, 2, 16, 1e-6) == 2
    assert chunk_count(540, 3, 16, 0.0) == 3
    assert chunk_count(1, 2, 16, None) == 1  # never more chunks than genomes
    assert chunk_count(0, 2, 16, None) == 1


def test_a_pool_cuts_a_cheap_batch_into_one_chunk_per_worker() -> None:
    task = qdmod.tasks.Sphere(dim=4)
    genomes = np.random.default_rng(0).normal(size=(64, 4))
    with Evaluator(task, workers=2) as evaluator:
        first = evaluator.evaluate(genomes)
        assert evaluator.last_chunks == 32  # nothing measured yet
        second = evaluator.evaluate(genomes)
        assert evaluator.last_chunks == 2
    assert np.array_equal(first.fitness, second.fitness)
    assert np.array_equal(first.fitness, task.evaluate(genomes).fitness)
