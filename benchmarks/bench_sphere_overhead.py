"""Optimizer overhead: qdmod's MAP-Elites against a raw pyribs loop on the 100-D sphere.

Both run pyribs' sphere-example MAP-Elites configuration (GridArchive 100 x 100,
GaussianEmitter sigma 0.5, x0 = 0, 540 solutions per iteration, no crossover) for the
same number of iterations, in one process, one after the other. qdmod additionally keeps
an id, parents, birth and operator for every individual and records metrics after every
batch; it runs once without and once with its SQLite lineage store. Prints the wall
times, the ratio to pyribs, the cost of lineage recording, QD-scores and coverages.

Usage::

    python benchmarks/bench_sphere_overhead.py [--iterations 1000] [--repeats 3] [--seed 1]

Targets: QD-scores equal within noise; qdmod at most 1.5x the raw loop's time; lineage
recording at most 30% on top.

The measuring code is ``qdmod.bench.perf.sphere_overhead``; ``qdmod bench perf --only
sphere`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse

from qdmod.bench.perf.sphere_overhead import (
    BATCH,
    LINEAGE_TARGET,
    RATIO_TARGET,
    sphere_overhead_runs,
    sphere_overhead_summary,
)


def main() -> None:
    """Runs both loops ``--repeats`` times, alternating, and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    runs = sphere_overhead_runs(args.iterations, args.repeats, args.seed)
    print(f"100-D sphere, {args.iterations} iterations x {BATCH} solutions, "
          f"{args.repeats} repeats (alternating)")
    print(f"{'loop':8} {'seconds':>9} {'qd_score':>14} {'coverage':>9}")
    for row in runs.itertuples():
        print(f"{row.loop:8} {row.seconds:9.2f} {row.qd_score:14.1f} {row.coverage:9.4f}")
    s = sphere_overhead_summary(runs)
    print(f"median time ratio qdmod / pyribs: {s['ratio']:.3f} (target <= {RATIO_TARGET:g})")
    print(f"lineage recording cost: {100 * s['lineage_cost']:.1f}% of qdmod's time "
          f"(target <= {100 * LINEAGE_TARGET:.0f}%)")
    print(f"QD-score   pyribs {s['qd_score_pyribs']:.1f} +- {s['qd_score_std_pyribs']:.1f}   "
          f"qdmod {s['qd_score_qdmod']:.1f} +- {s['qd_score_std_qdmod']:.1f}")
    print(f"coverage   pyribs {s['coverage_pyribs']:.4f} +- {s['coverage_std_pyribs']:.4f}   "
          f"qdmod {s['coverage_qdmod']:.4f} +- {s['coverage_std_qdmod']:.4f}")


if __name__ == "__main__":
    main()
