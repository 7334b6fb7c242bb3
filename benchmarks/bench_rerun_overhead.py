"""Cost of the Rerun live view on a robot run: the same run with and without RerunLogger.

A real run: MAP-Elites on the locomotion task (flat terrain, ``--sim-seconds`` measured
after ``--warmup-seconds``), ``--evaluations`` evaluations in batches of
``--batch-size``, one process, lineage recorded (with genomes) as by default. It runs
once without a logger and once with ``RerunLogger(save=...)`` writing an .rrd file
with its default throttling (3 % budget), alternately ``--repeats`` times; the same seed
makes both runs evaluate the same robots. Prints, per repeat and as medians, the wall
times and the process CPU times (all threads, so Rerun's background threads count;
less disturbed by other work on a shared machine than the wall time), their ratios,
the logger's own account of the time it spent (setup, batches, close), and the
recording's size. On a machine shared with other work the wall and CPU ratios vary by
several percent from repeat to repeat; the logger's own account does not.

Usage::

    python benchmarks/bench_rerun_overhead.py [--evaluations 200] [--batch-size 20]
        [--sim-seconds 5] [--warmup-seconds 1] [--repeats 3] [--seed 1]

Target: ratio at most 1.05.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import qdmod
from qdmod.logging import RerunLogger
from qdmod.robots import Locomotion


def timed_run(args: argparse.Namespace, directory: Path, rrd: Path | None
              ) -> tuple[float, float, float]:
    """One run; returns (wall seconds, CPU seconds, logger's own seconds).

    The logger's own time is its setup (``on_start``, timed here), the time it spent
    on the batches and the final state (:attr:`RerunLogger.spent`) and its ``close``.
    """
    task = Locomotion("flat", sim_seconds=args.sim_seconds, warmup_seconds=args.warmup_seconds)
    log = None if rrd is None else RerunLogger(save=rrd)
    wall, cpu = time.perf_counter(), time.process_time()
    opt = qdmod.Optimizer("map-elites", task, seed=args.seed, run_dir=directory,
                          callbacks=[] if log is None else [log],
                          strategy_params={"batch_size": args.batch_size,
                                           "init_size": args.batch_size})
    own = 0.0
    if log is not None:
        started = time.perf_counter()
        log.on_start(opt)  # the recording's setup; run() finds it made
        own = time.perf_counter() - started
    opt.run(args.evaluations)
    if log is not None:
        started = time.perf_counter()
        log.close()
        own += time.perf_counter() - started + log.spent
    opt.close()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    task.close()
    return wall, cpu, own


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
    plain, logged = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            plain.append(timed_run(args, Path(tmp) / f"plain-{repeat}", None))
            rrd = Path(tmp) / f"run-{repeat}.rrd"
            logged.append(timed_run(args, Path(tmp) / f"logged-{repeat}", rrd))
            (pw, pc, _), (lw, lc, own) = plain[-1], logged[-1]
            print(f"repeat {repeat}: without {pw:.2f} s wall / {pc:.2f} s CPU, with "
                  f"RerunLogger {lw:.2f} s / {lc:.2f} s (logger's own account {own:.2f} s), "
                  f".rrd {rrd.stat().st_size / 1e6:.2f} MB", flush=True)

    def median(runs: list[tuple[float, float, float]], k: int) -> float:
        return statistics.median(run[k] for run in runs)

    print(f"{args.evaluations} evaluations of {args.sim_seconds + args.warmup_seconds:g} s "
          f"simulated, batches of {args.batch_size}, medians of {args.repeats}")
    print(f"wall: {median(plain, 0):.2f} s without, {median(logged, 0):.2f} s with "
          f"RerunLogger(save=...): ratio {median(logged, 0) / median(plain, 0):.3f}")
    print(f"CPU:  {median(plain, 1):.2f} s without, {median(logged, 1):.2f} s with: "
          f"ratio {median(logged, 1) / median(plain, 1):.3f}")
    print(f"logger's own account (setup + batches + close): "
          f"{median(logged, 2):.2f} s = {median(logged, 2) / median(logged, 0):.1%} of the run "
          "(target: <= 5 %)")


if __name__ == "__main__":
    main()
