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

The measuring code is ``qdmod.bench.perf.rerun_overhead``; ``qdmod bench perf --only
rerun`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse

import pandas as pd

from qdmod.bench.perf.rerun_overhead import (
    OWN_SHARE_TARGET,
    rerun_overhead_rows,
    rerun_overhead_summary,
)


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
