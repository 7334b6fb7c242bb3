"""Cost of lineage recording on a robot run: the same seeded run with and without it.

Usage::

    python benchmarks/bench_lineage_overhead.py [--evaluations 200] [--repeats 3]

Both runs evaluate exactly the same robots (same seed); the lineage run also writes
every individual, its genome (JSON) and its membership events to SQLite. Prints the
wall times, the median overhead and the store's size, and, because a shared machine
makes whole-run timings noisy, the time spent inside the lineage recorder as a share of
the same run's wall time (measured in one run). Target: at most 3%.

The measuring code is ``qdmod.bench.perf.lineage_overhead``; ``qdmod bench perf --only
lineage`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse

from qdmod.bench.perf.lineage_overhead import (
    RECORDER_SHARE_TARGET,
    lineage_overhead_runs,
    lineage_overhead_summary,
)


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
