"""Parallel efficiency: robot evaluations per second in-process, with 2 local worker
processes, and on a 2-worker Dask cluster on this machine; and Dask's per-task overhead.

Usage::

    python benchmarks/bench_parallel.py [--robots 48] [--sim-seconds 20]

Every backend evaluates the same random robots (same results, bit for bit: checked).
Target: at least 1.8x the in-process rate with 2 workers.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from distributed import Client, LocalCluster

import qdmod
from qdmod.evaluation import Evaluator
from qdmod.individuals import object_array


def rate(evaluator: Evaluator, warmup: np.ndarray,
         genomes: np.ndarray) -> tuple[float, np.ndarray]:
    """Evaluations per second of one batch, after a warm-up batch of other robots (which
    starts every worker and builds its world; other robots, since Dask would otherwise
    return its cached results), and the fitness."""
    evaluator.evaluate(warmup)
    start = time.perf_counter()
    out = evaluator.evaluate(genomes)
    return len(genomes) / (time.perf_counter() - start), out.fitness


def main() -> None:
    """Prints evaluations/s per backend, speed-ups and Dask's per-task overhead."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=48)
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    args = parser.parse_args()
    task = qdmod.robots.Locomotion(sim_seconds=args.sim_seconds)
    rng = np.random.default_rng(0)
    genomes = object_array([task.representation.random_one(rng) for _ in range(args.robots)])
    warmup = object_array([task.representation.random_one(rng) for _ in range(8)])
    rows = []
    serial, reference = rate(Evaluator(task), warmup, genomes)
    rows.append(("in-process", serial))
    with Evaluator(task, workers=2) as pool:
        pooled, fitness = rate(pool, warmup, genomes)
    assert np.array_equal(fitness, reference, equal_nan=True)
    rows.append(("2 local processes", pooled))
    with (LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                       dashboard_address=None) as cluster, Client(cluster) as client):
        with Evaluator(task, workers=2, executor=client.get_executor()) as dask:
            dasked, fitness = rate(dask, warmup, genomes)
        assert np.array_equal(fitness, reference, equal_nan=True)
        n = 200
        start = time.perf_counter()
        client.gather(client.map(lambda x: x, range(n), pure=False))
        per_task_ms = (time.perf_counter() - start) / n * 1e3
    rows.append(("Dask, 2 workers", dasked))
    print(f"{args.robots} random robots, {args.sim_seconds} s + 2 s each")
    print(f"{'backend':20} {'evals/s':>8} {'speed-up':>9}")
    for name, value in rows:
        print(f"{name:20} {value:8.2f} {value / serial:8.2f}x")
    print(f"Dask per-task overhead (no-op tasks): {per_task_ms:.2f} ms; target speed-up >= 1.8x")


if __name__ == "__main__":
    main()
