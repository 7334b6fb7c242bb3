"""Cost of lineage recording on a robot run: the same seeded run with and without it.

Both runs (MAP-Elites on the flat locomotion task, batches of 50, seed 1, one process)
evaluate exactly the same robots; the lineage run also writes every individual, its
genome (JSON) and its membership events to SQLite. Because a shared machine makes
whole-run timings noisy, the time spent inside the lineage recorder is also measured,
as a share of the same run's wall time.

Usage::

    python -m benchmarks.lineage_overhead [--evaluations 200] [--repeats 3]

Prints the wall times, the median overhead, the store's size and the recorder's share
of the same run's wall time. Target: at most 3 %. ``qdmod bench perf --only lineage``
measures the same in the suite's table.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

import qdmod
from benchmarks.measurement import Measurement, at_most
from qdmod.paper import paper_task

#: Target: time inside the lineage recorder at most this share of the run's wall time.
RECORDER_SHARE_TARGET = 0.03


def _timed(on_batch: Callable[..., None], spent: list[float]) -> Callable[..., None]:
    """``on_batch`` that appends the seconds of every call to ``spent``."""
    def wrapper(*args: Any, **kwargs: Any) -> None:
        start = time.perf_counter()
        on_batch(*args, **kwargs)
        spent.append(time.perf_counter() - start)

    return wrapper


def robot_run(evaluations: int, lineage: bool, sim_seconds: float) -> tuple[float, int, float]:
    """One seeded MAP-Elites robot run in a temporary directory.

    Parameters
    ----------
    evaluations : int
        Robots evaluated (batches of 50).
    lineage : bool
        Record the lineage (with genomes) in the run directory.
    sim_seconds : float
        Measured duration of each evaluation (s), after a 2 s warm-up.

    Returns
    -------
    tuple
        ``(seconds of the run, bytes of lineage.sqlite (0 without), seconds inside the
        lineage recorder)``.
    """
    spent: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        task = paper_task("map-elites", sim_seconds=sim_seconds)
        start = time.perf_counter()
        with qdmod.Optimizer("map-elites", task, seed=1, run_dir=tmp, lineage=lineage,
                             strategy_params={"init_size": 50, "batch_size": 50}) as opt:
            if opt.lineage is not None:
                opt.lineage.on_batch = _timed(opt.lineage.on_batch, spent)
            opt.run(evaluations)
        seconds = time.perf_counter() - start
        task.close()
        store = Path(tmp) / "lineage.sqlite"
        size = store.stat().st_size if store.exists() else 0
    return seconds, size, sum(spent)


def lineage_overhead_runs(evaluations: int = 200, repeats: int = 3,
                          sim_seconds: float = 20.0) -> pd.DataFrame:
    """Runs without and with lineage, alternating, after one short warm-up run.

    Parameters
    ----------
    evaluations : int
        Robots per run.
    repeats : int
        Pairs of runs.
    sim_seconds : float
        Measured duration of each evaluation (s).

    Returns
    -------
    pandas.DataFrame
        One row per run: ``repeat``, ``lineage`` (bool), ``evaluations``,
        ``sim_seconds``, ``seconds``, ``store_bytes``, ``recorder_seconds`` and
        ``recorder_share`` (recorder seconds / run seconds).
    """
    robot_run(50, True, 1.0)  # warms up imports and shape caches
    rows = []
    for r in range(repeats):
        for lineage in (False, True):
            seconds, size, recording = robot_run(evaluations, lineage, sim_seconds)
            rows.append({"repeat": r, "lineage": lineage, "evaluations": evaluations,
                         "sim_seconds": sim_seconds, "seconds": seconds,
                         "store_bytes": size, "recorder_seconds": recording,
                         "recorder_share": recording / seconds})
    return pd.DataFrame(rows)


def lineage_overhead_summary(runs: pd.DataFrame) -> dict[str, float]:
    """The figures of :func:`lineage_overhead_runs`.

    Parameters
    ----------
    runs : pandas.DataFrame
        As returned by :func:`lineage_overhead_runs`.

    Returns
    -------
    dict
        ``overhead`` (median seconds with / without lineage - 1), ``recorder_share``
        (median over the lineage runs), ``store_bytes`` (of the last lineage run) and
        ``seconds_without`` / ``seconds_with`` (medians).
    """
    without = runs.loc[~runs["lineage"]]
    with_ = runs.loc[runs["lineage"]]
    return {"seconds_without": float(without["seconds"].median()),
            "seconds_with": float(with_["seconds"].median()),
            "overhead": with_["seconds"].median() / without["seconds"].median() - 1,
            "recorder_share": float(with_["recorder_share"].median()),
            "store_bytes": float(with_["store_bytes"].iloc[-1])}


def lineage_overhead_measurements(runs: pd.DataFrame) -> list[Measurement]:
    """The performance-table rows of :func:`lineage_overhead_runs`.

    Parameters
    ----------
    runs : pandas.DataFrame
        As returned by :func:`lineage_overhead_runs`.

    Returns
    -------
    list of Measurement
        Median run times without and with lineage, their difference, the recorder's
        share of the run and the store's size.
    """
    s = lineage_overhead_summary(runs)
    evaluations = int(runs["evaluations"].iloc[0])
    conditions = (f"MAP-Elites, flat, {evaluations} robots of "
                  f"{runs['sim_seconds'].iloc[0]:g}+2 s, 1 process, "
                  f"median of {runs['repeat'].nunique()}")
    return [
        Measurement("lineage", f"robot run without lineage: {conditions}",
                    s["seconds_without"], "s"),
        Measurement("lineage", f"robot run with lineage (genomes): {conditions}",
                    s["seconds_with"], "s"),
        Measurement("lineage", f"whole-run difference (noisy): {conditions}",
                    100 * s["overhead"], "%"),
        Measurement("lineage", f"time inside the lineage recorder: {conditions}",
                    100 * s["recorder_share"], "%", at_most(100 * RECORDER_SHARE_TARGET)),
        Measurement("lineage", f"lineage store size: {evaluations} robots with genomes",
                    s["store_bytes"] / 1024, "KiB"),
    ]

def main() -> None:
    """Alternates runs with and without lineage and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    args = parser.parse_args()
    runs = lineage_overhead_runs(args.evaluations, args.repeats, args.sim_seconds)
    without = runs.loc[~runs["lineage"], "seconds"]
    with_ = runs.loc[runs["lineage"], "seconds"]
    s = lineage_overhead_summary(runs)
    print(f"MAP-Elites on locomotion (flat), {args.evaluations} evaluations of "
          f"{args.sim_seconds} s + 2 s, {args.repeats} repeats (alternating), 1 process")
    print(f"without lineage: {', '.join(f'{v:.2f}' for v in without)} s")
    print(f"with lineage:    {', '.join(f'{v:.2f}' for v in with_)} s")
    print(f"whole-run difference: {100 * s['overhead']:+.2f}% (noisy on a shared machine)")
    print(f"time inside the lineage recorder: {100 * s['recorder_share']:.3f}% of the run's "
          f"wall time (target <= {100 * RECORDER_SHARE_TARGET:g}%); store "
          f"{s['store_bytes'] / 1024:.0f} KiB for {args.evaluations} robots")


if __name__ == "__main__":
    main()
