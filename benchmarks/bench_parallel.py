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

The measuring code is ``qdmod.bench.perf.parallel``; ``qdmod bench perf --only
parallel`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse

import numpy as np

from qdmod.bench.perf.parallel import SPEEDUP_TARGET, parallel_runs, parallel_summary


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
