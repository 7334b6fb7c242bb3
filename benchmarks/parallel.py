"""Parallel efficiency: robot evaluations per second, and Dask's per-task overhead.

The rates are measured in-process, with 1 and 2 local worker processes and on a 2-worker
Dask cluster on this machine.

Every backend evaluates the same random robots in each repeat (same results, bit for
bit: checked); each repeat draws new robots, so that Dask cannot answer from its cache
of identical tasks. The backends are interleaved, so the speed-up of a repeat compares
rates measured at nearly the same time.

Usage::

    python -m benchmarks.parallel [--robots 64] [--sim-seconds 20] [--repeats 3]

The speed-up is the median over repeats of the ratio measured within one repeat.
Target: at least 1.8x the in-process rate with 2 workers. ``qdmod bench perf --only
parallel`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass
from multiprocessing import get_context

import numpy as np
import pandas as pd

import qdmod
from benchmarks.measurement import Measurement, at_least
from qdmod.evaluation import Evaluator
from qdmod.individuals import object_array

#: Target: at least this speed-up over in-process with 2 workers.
SPEEDUP_TARGET = 1.8
#: Worker count of each backend (for the parallel efficiency = speed-up / workers).
WORKERS = {"in-process": 1, "1 local process": 1, "2 local processes": 2,
           "Dask, 2 workers": 2}


@dataclass
class ParallelRuns:
    """The measurements of :func:`parallel_runs`.

    Attributes
    ----------
    rates : pandas.DataFrame
        One row per backend and repeat: ``backend``, ``workers``, ``repeat``,
        ``evals_per_s`` and ``speedup`` (over in-process in the same repeat).
    dask_task_ms : list of float
        Milliseconds per no-op Dask task, one figure per measurement.
    robots : int
        Robots per batch.
    sim_seconds : float
        Measured duration of each evaluation (s), after a 2 s warm-up.
    """

    rates: pd.DataFrame
    dask_task_ms: list[float]
    robots: int
    sim_seconds: float


def rate(evaluator: Evaluator, genomes: np.ndarray) -> tuple[float, np.ndarray]:
    """Evaluations per second of one batch, and its fitness.

    Parameters
    ----------
    evaluator : Evaluator
    genomes : numpy.ndarray
        The batch.

    Returns
    -------
    tuple
        ``(evaluations per second, fitness array)``.
    """
    start = time.perf_counter()
    out = evaluator.evaluate(genomes)
    return len(genomes) / (time.perf_counter() - start), out.fitness


def dask_task_overhead(client: object, n: int = 200) -> float:
    """Milliseconds per no-op task submitted and gathered through ``client``.

    Parameters
    ----------
    client : distributed.Client
    n : int
        Tasks submitted at once.

    Returns
    -------
    float
    """
    start = time.perf_counter()
    client.gather(client.map(lambda x: x, range(n), pure=False))
    return (time.perf_counter() - start) / n * 1e3


def parallel_runs(robots: int = 64, sim_seconds: float = 20.0, repeats: int = 3,
                  chunks_per_worker: int | None = None) -> ParallelRuns:
    """Evaluations per second of every backend, interleaved, ``repeats`` times.

    Parameters
    ----------
    robots : int
        Random robots per batch (new ones in every repeat).
    sim_seconds : float
        Measured duration of each evaluation (s).
    repeats : int
        Rounds over the backends.
    chunks_per_worker : int, optional
        Overrides the Evaluator's default.

    Returns
    -------
    ParallelRuns

    Raises
    ------
    AssertionError
        When a backend's fitnesses differ from in-process ones.
    """
    from distributed import Client, LocalCluster

    task = qdmod.robots.Locomotion(sim_seconds=sim_seconds)
    rng = np.random.default_rng(0)

    def draw(n: int) -> np.ndarray:
        return object_array([task.representation.random_one(rng) for _ in range(n)])

    extra = {} if chunks_per_worker is None else {"chunks_per_worker": chunks_per_worker}
    rows = []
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
        warmup = draw(8)  # starts every worker and builds its world
        for evaluator in backends.values():
            evaluator.evaluate(warmup)
        for r in range(repeats):
            genomes = draw(robots)
            reference = serial = None
            for name, evaluator in backends.items():
                value, fitness = rate(evaluator, genomes)
                if reference is None:
                    reference, serial = fitness, value
                assert np.array_equal(fitness, reference, equal_nan=True), name
                rows.append({"backend": name, "workers": WORKERS[name], "repeat": r,
                             "evals_per_s": value, "speedup": value / serial})
        overhead = [dask_task_overhead(client) for _ in range(3)]
    task.close()
    return ParallelRuns(pd.DataFrame(rows), overhead, robots, sim_seconds)


def parallel_summary(runs: ParallelRuns) -> pd.DataFrame:
    """Per backend: median rate and the median, least and largest speed-up.

    Parameters
    ----------
    runs : ParallelRuns

    Returns
    -------
    pandas.DataFrame
        Indexed by backend (in the order measured): ``workers``, ``evals_per_s``,
        ``speedup``, ``speedup_min``, ``speedup_max``, ``efficiency`` (median speed-up
        / workers).
    """
    grouped = runs.rates.groupby("backend", sort=False)
    out = grouped.agg(workers=("workers", "first"), evals_per_s=("evals_per_s", "median"),
                      speedup=("speedup", "median"), speedup_min=("speedup", "min"),
                      speedup_max=("speedup", "max"))
    out["efficiency"] = out["speedup"] / out["workers"]
    return out


def parallel_measurements(runs: ParallelRuns) -> list[Measurement]:
    """The performance-table rows of :func:`parallel_runs`.

    Parameters
    ----------
    runs : ParallelRuns

    Returns
    -------
    list of Measurement
        Evaluations per second of every backend; speed-up over in-process of the
        others and parallel efficiency (speed-up / workers) of those with several
        workers, judged for 2 workers; Dask's per-task overhead.
    """
    summary = parallel_summary(runs)
    repeats = runs.rates["repeat"].nunique()
    conditions = (f"{runs.robots} random robots of {runs.sim_seconds:g}+2 s, "
                  f"median of {repeats}")
    out = [Measurement("parallel", f"evaluations/s, {name}: {conditions}", row.evals_per_s,
                       "evals/s") for name, row in summary.iterrows()]
    for name, row in summary.iloc[1:].iterrows():
        two = row.workers == 2
        out.append(Measurement("parallel", f"speed-up over in-process, {name}: {conditions}",
                               row.speedup, "x", at_least(SPEEDUP_TARGET) if two else None))
        if row.workers > 1:
            out.append(Measurement(
                "parallel", f"parallel efficiency (speed-up / workers), {name}: {conditions}",
                100 * row.efficiency, "%", at_least(100 * SPEEDUP_TARGET / 2) if two else None))
    out.append(Measurement(
        "parallel", f"Dask per-task overhead: 200 no-op tasks, 2 workers, median of "
                    f"{len(runs.dask_task_ms)}", float(np.median(runs.dask_task_ms)), "ms"))
    return out

def main() -> None:
    """Prints evaluations/s per backend, speed-ups and Dask's per-task overhead."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=64)
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunks-per-worker", type=int, default=None,
                        help="override the Evaluator's default")
    args = parser.parse_args()
    runs = parallel_runs(args.robots, args.sim_seconds, args.repeats, args.chunks_per_worker)
    print(f"{args.robots} random robots x {args.repeats} repeats, "
          f"{args.sim_seconds} s + 2 s each")
    print(f"{'backend':20} {'evals/s':>8} {'speed-up':>9} {'range':>13}")
    for name, row in parallel_summary(runs).iterrows():
        print(f"{name:20} {row.evals_per_s:8.2f} {row.speedup:8.2f}x "
              f"{row.speedup_min:6.2f}-{row.speedup_max:.2f}x")
    print(f"Dask per-task overhead (no-op tasks): {np.median(runs.dask_task_ms):.2f} ms; "
          f"target speed-up >= {SPEEDUP_TARGET:g}x at 2 workers")


if __name__ == "__main__":
    main()
