"""Parallel efficiency: robot evaluations per second in-process, with 1 and 2 local
worker processes, and on a 2-worker Dask cluster on this machine; and Dask's per-task
overhead.

Usage::

    python benchmarks/bench_parallel.py [--robots 64] [--sim-seconds 20] [--repeats 3]

Every backend evaluates the same random robots in each repeat (same results, bit for
bit: checked); each repeat draws new robots, so that Dask cannot answer from its cache
of identical tasks. The machine is shared, so the backends are interleaved and the
speed-up is the median over repeats of the ratio measured within one repeat.
Target: at least 1.8x the in-process rate with 2 workers.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import ExitStack
from multiprocessing import get_context

import numpy as np
from distributed import Client, LocalCluster

import qdmod
from qdmod.evaluation import Evaluator
from qdmod.individuals import object_array


def rate(evaluator: Evaluator, genomes: np.ndarray) -> tuple[float, np.ndarray]:
    """Evaluations per second of one batch, and its fitness."""
    start = time.perf_counter()
    out = evaluator.evaluate(genomes)
    return len(genomes) / (time.perf_counter() - start), out.fitness


def dask_task_overhead(client: Client, n: int = 200) -> float:
    """Milliseconds per no-op task submitted and gathered through ``client``."""
    start = time.perf_counter()
    client.gather(client.map(lambda x: x, range(n), pure=False))
    return (time.perf_counter() - start) / n * 1e3


def main() -> None:
    """Prints evaluations/s per backend, speed-ups and Dask's per-task overhead."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=64)
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunks-per-worker", type=int, default=None,
                        help="override the Evaluator's default")
    args = parser.parse_args()
    task = qdmod.robots.Locomotion(sim_seconds=args.sim_seconds)
    rng = np.random.default_rng(0)

    def robots(n: int) -> np.ndarray:
        return object_array([task.representation.random_one(rng) for _ in range(n)])

    extra = {} if args.chunks_per_worker is None else {"chunks_per_worker": args.chunks_per_worker}
    with ExitStack() as stack:
        one = stack.enter_context(ProcessPoolExecutor(1, mp_context=get_context("spawn")))
        cluster = stack.enter_context(LocalCluster(
            n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None))
        client = stack.enter_context(Client(cluster))
        backends = {
            "in-process": Evaluator(task),
            "1 local process": stack.enter_context(Evaluator(task, executor=one, **extra)),
            "2 local processes": stack.enter_context(Evaluator(task, workers=2, **extra)),
            "Dask, 2 workers": stack.enter_context(Evaluator(task, executor=client, **extra)),
        }
        warmup = robots(8)  # starts every worker and builds its world
        for evaluator in backends.values():
            evaluator.evaluate(warmup)
        rates: dict[str, list[float]] = {name: [] for name in backends}
        for _ in range(args.repeats):
            genomes = robots(args.robots)
            reference = None
            for name, evaluator in backends.items():
                value, fitness = rate(evaluator, genomes)
                if reference is None:
                    reference = fitness
                assert np.array_equal(fitness, reference, equal_nan=True), name
                rates[name].append(value)
        overhead = float(np.median([dask_task_overhead(client) for _ in range(3)]))
    serial = np.asarray(rates["in-process"])
    print(f"{args.robots} random robots x {args.repeats} repeats, "
          f"{args.sim_seconds} s + 2 s each")
    print(f"{'backend':20} {'evals/s':>8} {'speed-up':>9} {'range':>13}")
    for name, values in rates.items():
        ratios = np.asarray(values) / serial
        print(f"{name:20} {np.median(values):8.2f} {np.median(ratios):8.2f}x "
              f"{ratios.min():6.2f}-{ratios.max():.2f}x")
    print(f"Dask per-task overhead (no-op tasks): {overhead:.2f} ms; "
          "target speed-up >= 1.8x at 2 workers")


if __name__ == "__main__":
    main()
