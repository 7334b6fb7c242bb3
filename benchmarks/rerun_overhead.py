"""Cost of the Rerun live view on a robot run: the same run with and without RerunLogger.

A real run: MAP-Elites on the flat locomotion task, one process, lineage recorded (with
genomes) as by default. It runs once without a logger and once with
``RerunLogger(save=...)`` writing an .rrd file with its default throttling (3 %
budget), alternately; the same seed makes both runs evaluate the same robots. Measured:
wall times, process CPU times (all threads, so Rerun's background threads count; less
disturbed by other work on a shared machine than the wall time), the logger's own
account of the time it spent (setup, batches, close) and the recording's size.

Usage::

    python -m benchmarks.rerun_overhead [--evaluations 200] [--batch-size 20]
        [--sim-seconds 5] [--warmup-seconds 1] [--repeats 3] [--seed 1]

Prints, per repeat and as medians, the wall and CPU times and their ratios, the
logger's own account and the recording's size. On a machine shared with other work
the wall and CPU ratios vary by several percent from repeat to repeat; the logger's
own account does not. Target: ratio at most 1.05. ``qdmod bench perf --only rerun``
measures the same in the suite's table.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd

import qdmod
from benchmarks.measurement import Measurement, at_most
from qdmod.robots import Locomotion
from qdmod.viewer import RerunLogger

#: Targets: run time with the logger at most this many times the time without, and
#: the logger's own account at most this share of the run.
RATIO_TARGET = 1.05
OWN_SHARE_TARGET = 0.05


def timed_run(directory: Path, rrd: Path | None, evaluations: int = 200,
              batch_size: int = 20, sim_seconds: float = 5.0, warmup_seconds: float = 1.0,
              seed: int = 1) -> tuple[float, float, float]:
    """One run, with a RerunLogger saving to ``rrd`` or (None) without.

    The logger's own time is its setup (``on_start``, timed here), the time it spent
    on the batches and the final state (:attr:`RerunLogger.spent`) and its ``close``.

    Parameters
    ----------
    directory : Path
        The run directory.
    rrd : Path or None
        Where the logger saves its recording; None runs without a logger.
    evaluations, batch_size : int
        Robots evaluated, and per batch (also the initial batch).
    sim_seconds, warmup_seconds : float
        Measured and warm-up durations of each evaluation (s).
    seed : int
        The run's seed.

    Returns
    -------
    tuple of float
        ``(wall seconds, CPU seconds, logger's own seconds)``.
    """
    task = Locomotion("flat", sim_seconds=sim_seconds, warmup_seconds=warmup_seconds)
    log = None if rrd is None else RerunLogger(save=rrd)
    wall, cpu = time.perf_counter(), time.process_time()
    opt = qdmod.Optimizer("map-elites", task, seed=seed, run_dir=directory,
                          callbacks=[] if log is None else [log],
                          strategy_params={"batch_size": batch_size, "init_size": batch_size})
    own = 0.0
    if log is not None:
        started = time.perf_counter()
        log.on_start(opt)  # the recording's setup; run() finds it made
        own = time.perf_counter() - started
    opt.run(evaluations)
    if log is not None:
        started = time.perf_counter()
        log.close()
        own += time.perf_counter() - started + log.spent
    opt.close()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    task.close()
    return wall, cpu, own


def rerun_overhead_rows(evaluations: int = 200, batch_size: int = 20,
                        sim_seconds: float = 5.0, warmup_seconds: float = 1.0,
                        repeats: int = 3, seed: int = 1) -> Iterator[dict]:
    """Runs without and with the logger, alternating, a row per run as each ends.

    Parameters
    ----------
    evaluations, batch_size : int
        Robots per run, and per batch.
    sim_seconds, warmup_seconds : float
        Measured and warm-up durations of each evaluation (s).
    repeats : int
        Pairs of runs.
    seed : int
        Seed of every run.

    Yields
    ------
    dict
        ``repeat``, ``logger`` (bool), the sizes (``evaluations``, ``batch_size``,
        ``sim_seconds``, ``warmup_seconds``), ``wall_s``, ``cpu_s``, ``own_s`` (0
        without the logger) and ``rrd_bytes`` (0 without).
    """
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(repeats):
            for logger in (False, True):
                name = "logged" if logger else "plain"
                rrd = Path(tmp) / f"run-{repeat}.rrd" if logger else None
                wall, cpu, own = timed_run(Path(tmp) / f"{name}-{repeat}", rrd, evaluations,
                                           batch_size, sim_seconds, warmup_seconds, seed)
                yield {"repeat": repeat, "logger": logger, "evaluations": evaluations,
                       "batch_size": batch_size, "sim_seconds": sim_seconds,
                       "warmup_seconds": warmup_seconds, "wall_s": wall, "cpu_s": cpu,
                       "own_s": own, "rrd_bytes": rrd.stat().st_size if rrd else 0}


def rerun_overhead_summary(runs: pd.DataFrame) -> dict[str, float]:
    """The figures of :func:`rerun_overhead_rows`: medians and their ratios.

    Parameters
    ----------
    runs : pandas.DataFrame
        The rows of :func:`rerun_overhead_rows`.

    Returns
    -------
    dict
        ``wall_without``, ``wall_with``, ``cpu_without``, ``cpu_with``, ``own`` (median
        seconds), ``wall_ratio``, ``cpu_ratio`` (with / without) and ``own_share``
        (median own seconds / median wall seconds with the logger).
    """
    columns = ["wall_s", "cpu_s", "own_s"]
    plain = runs.loc[~runs["logger"], columns].median()
    logged = runs.loc[runs["logger"], columns].median()
    return {"wall_without": float(plain["wall_s"]), "wall_with": float(logged["wall_s"]),
            "cpu_without": float(plain["cpu_s"]), "cpu_with": float(logged["cpu_s"]),
            "own": float(logged["own_s"]),
            "wall_ratio": float(logged["wall_s"] / plain["wall_s"]),
            "cpu_ratio": float(logged["cpu_s"] / plain["cpu_s"]),
            "own_share": float(logged["own_s"] / logged["wall_s"])}


def rerun_overhead_measurements(runs: pd.DataFrame) -> list[Measurement]:
    """The performance-table rows of :func:`rerun_overhead_rows`.

    Parameters
    ----------
    runs : pandas.DataFrame
        The rows of :func:`rerun_overhead_rows`.

    Returns
    -------
    list of Measurement
        Median wall times without and with the logger, wall and CPU ratios, the
        logger's own share and the recording's size.
    """
    s = rerun_overhead_summary(runs)
    first = runs.iloc[0]
    evaluations = int(first["evaluations"])
    conditions = (f"MAP-Elites, flat, {evaluations} robots of {first['sim_seconds']:g}+"
                  f"{first['warmup_seconds']:g} s, batches of {int(first['batch_size'])}, "
                  f"median of {runs['repeat'].nunique()}")
    rrd = runs.loc[runs["logger"], "rrd_bytes"].median()
    return [
        Measurement("rerun", f"robot run without RerunLogger: {conditions}",
                    s["wall_without"], "s"),
        Measurement("rerun", f"robot run with RerunLogger(save=...): {conditions}",
                    s["wall_with"], "s"),
        Measurement("rerun", f"wall time with / without the logger: {conditions}",
                    s["wall_ratio"], "x", at_most(RATIO_TARGET)),
        Measurement("rerun", f"CPU time with / without the logger: {conditions}",
                    s["cpu_ratio"], "x", at_most(RATIO_TARGET)),
        Measurement("rerun", f"logger's own account (setup + batches + close): {conditions}",
                    100 * s["own_share"], "%", at_most(100 * OWN_SHARE_TARGET)),
        Measurement("rerun", f"recording size: {evaluations} robots", rrd / 1e6, "MB"),
    ]

def main() -> None:
    """Runs both variants and prints the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=200)
    parser.add_argument("--batch-size", type=int, default=20)
    parser.add_argument("--sim-seconds", type=float, default=5.0)
    parser.add_argument("--warmup-seconds", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rows = []
    for row in rerun_overhead_rows(args.evaluations, args.batch_size, args.sim_seconds,
                                   args.warmup_seconds, args.repeats, args.seed):
        rows.append(row)
        if row["logger"]:
            plain = rows[-2]
            print(f"repeat {row['repeat']}: without {plain['wall_s']:.2f} s wall / "
                  f"{plain['cpu_s']:.2f} s CPU, with RerunLogger {row['wall_s']:.2f} s / "
                  f"{row['cpu_s']:.2f} s (logger's own account {row['own_s']:.2f} s), "
                  f".rrd {row['rrd_bytes'] / 1e6:.2f} MB", flush=True)
    s = rerun_overhead_summary(pd.DataFrame(rows))
    print(f"{args.evaluations} evaluations of {args.sim_seconds + args.warmup_seconds:g} s "
          f"simulated, batches of {args.batch_size}, medians of {args.repeats}")
    print(f"wall: {s['wall_without']:.2f} s without, {s['wall_with']:.2f} s with "
          f"RerunLogger(save=...): ratio {s['wall_ratio']:.3f}")
    print(f"CPU:  {s['cpu_without']:.2f} s without, {s['cpu_with']:.2f} s with: "
          f"ratio {s['cpu_ratio']:.3f}")
    print(f"logger's own account (setup + batches + close): "
          f"{s['own']:.2f} s = {s['own_share']:.1%} of the run "
          f"(target: <= {OWN_SHARE_TARGET:.0%})")


if __name__ == "__main__":
    main()
