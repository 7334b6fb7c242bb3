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
Targets: at least 1.9x the in-process rate with 2 local processes, 1.8x with 2 Dask
workers; Dask's per-task overhead below 1 % of a robot chunk (the evaluation time of
the genomes of one chunk as the Dask evaluator cuts the batch). The load average is
printed with every figure. ``qdmod bench perf --only parallel`` measures the same in
the suite's table.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass
from multiprocessing import get_context

import numpy as np
import pandas as pd

import qdmod
from benchmarks.measurement import Measurement, at_least, at_most
from qdmod.evaluation import Evaluator
from qdmod.individuals import object_array

#: Targets: at least this speed-up over in-process with 2 workers, per backend kind.
SPEEDUP_TARGETS = {"2 local processes": 1.9, "Dask, 2 workers": 1.8}
#: Target: Dask's per-task overhead at most this percentage of a robot chunk.
OVERHEAD_TARGET = 1.0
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
    chunk_seconds : list of float
        Per repeat: the in-process seconds of one Dask chunk's genomes (seconds per
        robot in-process times robots per chunk of the Dask evaluator).
    """

    rates: pd.DataFrame
    dask_task_ms: list[float]
    robots: int
    sim_seconds: float
    chunk_seconds: list[float]


def load_average() -> float:
    """The machine's 1-minute load average (NaN where the OS does not tell it).

    Returns
    -------
    float
    """
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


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
    chunk_seconds: list[float] = []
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
            # Alternate the order, so that no backend always runs first (or last).
            order = list(backends) if r % 2 == 0 else list(backends)[::-1]
            measured = {name: (*rate(backends[name], genomes), load_average())
                        for name in order}
            serial, reference, _ = measured["in-process"]
            for name in backends:
                value, fitness, load = measured[name]
                assert np.array_equal(fitness, reference, equal_nan=True), name
                rows.append({"backend": name, "workers": WORKERS[name], "repeat": r,
                             "evals_per_s": value, "speedup": value / serial, "load": load})
            dask = backends["Dask, 2 workers"]
            chunk_seconds.append(len(genomes) / max(dask.last_chunks, 1) / serial)
        overhead = [dask_task_overhead(client) for _ in range(3)]
    task.close()
    return ParallelRuns(pd.DataFrame(rows), overhead, robots, sim_seconds, chunk_seconds)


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
        workers, judged for 2 workers (:data:`SPEEDUP_TARGETS`); Dask's per-task
        overhead, in ms and as a percentage of a robot chunk; the load average.
    """
    summary = parallel_summary(runs)
    repeats = runs.rates["repeat"].nunique()
    conditions = (f"{runs.robots} random robots of {runs.sim_seconds:g}+2 s, "
                  f"median of {repeats}")
    ratios = f"{conditions} ratios within a repeat, interleaved"
    out = [Measurement("parallel", f"evaluations/s, {name}: {conditions}", row.evals_per_s,
                       "evals/s") for name, row in summary.iterrows()]
    for name, row in summary.iloc[1:].iterrows():
        target = SPEEDUP_TARGETS.get(str(name))
        out.append(Measurement("parallel", f"speed-up over in-process, {name}: {ratios}",
                               row.speedup, "x", None if target is None else at_least(target)))
        if row.workers > 1:
            out.append(Measurement(
                "parallel", f"parallel efficiency (speed-up / workers), {name}: {ratios}",
                100 * row.efficiency, "%",
                None if target is None else at_least(100 * target / row.workers)))
    task_ms = float(np.median(runs.dask_task_ms))
    chunk_s = float(np.median(runs.chunk_seconds))
    out.append(Measurement(
        "parallel", f"Dask per-task overhead: 200 no-op tasks, 2 workers, median of "
                    f"{len(runs.dask_task_ms)}", task_ms, "ms"))
    out.append(Measurement(
        "parallel", f"Dask per-task overhead / a robot chunk ({chunk_s:.2f} s of "
                    f"evaluation): {conditions}", 100 * task_ms / 1e3 / chunk_s, "%",
        at_most(OVERHEAD_TARGET)))
    out.append(Measurement("parallel", f"load average (1 min), highest during the runs: "
                                       f"{conditions}", float(runs.rates["load"].max()), ""))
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
    print(f"load average at the start: {load_average():.2f}")
    runs = parallel_runs(args.robots, args.sim_seconds, args.repeats, args.chunks_per_worker)
    print(f"{args.robots} random robots x {args.repeats} repeats, "
          f"{args.sim_seconds} s + 2 s each (backends interleaved)")
    print(f"{'backend':20} {'evals/s':>8} {'speed-up':>9} {'range':>13} {'target':>7}")
    for name, row in parallel_summary(runs).iterrows():
        target = SPEEDUP_TARGETS.get(str(name))
        print(f"{name:20} {row.evals_per_s:8.2f} {row.speedup:8.2f}x "
              f"{row.speedup_min:6.2f}-{row.speedup_max:.2f}x "
              f"{'' if target is None else f'>= {target:g}x':>7}")
    task_ms = float(np.median(runs.dask_task_ms))
    chunk_s = float(np.median(runs.chunk_seconds))
    print(f"Dask per-task overhead (no-op tasks): {task_ms:.2f} ms = "
          f"{100 * task_ms / 1e3 / chunk_s:.2f}% of a robot chunk of {chunk_s:.2f} s "
          f"(target <= {OVERHEAD_TARGET:g}%)")
    print(f"load average during the runs: {runs.rates['load'].min():.2f}-"
          f"{runs.rates['load'].max():.2f}")


if __name__ == "__main__":
    main()
