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
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
from ribs.archives import GridArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler

import qdmod
from qdmod.tasks.sphere import sphere

DIM = 100
BATCH = 540


def raw_pyribs(iterations: int, seed: int) -> tuple[float, float, float]:
    """The raw pyribs loop; returns (seconds, qd_score, coverage)."""
    start = time.perf_counter()
    bound = DIM / 2 * 5.12
    archive = GridArchive(
        solution_dim=DIM, dims=(100, 100), ranges=[(-bound, bound)] * 2, seed=seed
    )
    emitter = GaussianEmitter(
        archive, sigma=0.5, x0=np.zeros(DIM), batch_size=BATCH, seed=seed + 1
    )
    scheduler = Scheduler(archive, [emitter])
    for _ in range(iterations):
        solutions = scheduler.ask()
        objectives, measures = sphere(solutions)
        scheduler.tell(objectives, measures)
    seconds = time.perf_counter() - start
    return seconds, float(archive.stats.qd_score), float(archive.stats.coverage)


def qdmod_run(iterations: int, seed: int, lineage: bool) -> tuple[float, float, float]:
    """The same algorithm through qdmod.Optimizer; returns (seconds, qd_score, coverage).

    With ``lineage`` every individual and membership event is also written to an SQLite
    lineage store (genomes not stored, the default for real vectors).
    """
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        strategy = qdmod.strategies.MapElites(
            selection="uniform", init_size=BATCH, batch_size=BATCH, p_crossover=0.0
        )
        opt = qdmod.Optimizer(strategy=strategy, task=qdmod.tasks.Sphere(dim=DIM), seed=seed,
                              run_dir=tmp, lineage=lineage)
        result = opt.run(evaluations=iterations * BATCH)
        opt.close()
        seconds = time.perf_counter() - start
    return seconds, float(result.archive.stats.qd_score), float(result.archive.stats.coverage)


def main() -> None:
    """Runs both loops ``--repeats`` times, alternating, and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rows = []
    for r in range(args.repeats):
        seed = args.seed + 10 * r
        rows.append(("pyribs", *raw_pyribs(args.iterations, seed)))
        rows.append(("qdmod", *qdmod_run(args.iterations, seed, lineage=False)))
        rows.append(("+lineage", *qdmod_run(args.iterations, seed, lineage=True)))
    print(f"100-D sphere, {args.iterations} iterations x {BATCH} solutions, "
          f"{args.repeats} repeats (alternating)")
    print(f"{'loop':8} {'seconds':>9} {'qd_score':>14} {'coverage':>9}")
    for name, sec, qd, cov in rows:
        print(f"{name:8} {sec:9.2f} {qd:14.1f} {cov:9.4f}")
    raw = np.array([row[1:] for row in rows if row[0] == "pyribs"])
    ours = np.array([row[1:] for row in rows if row[0] == "qdmod"])
    recorded = np.array([row[1:] for row in rows if row[0] == "+lineage"])
    ratio = np.median(ours[:, 0]) / np.median(raw[:, 0])
    print(f"median time ratio qdmod / pyribs: {ratio:.3f} (target <= 1.5)")
    lineage_cost = np.median(recorded[:, 0]) / np.median(ours[:, 0]) - 1
    print(f"lineage recording cost: {100 * lineage_cost:.1f}% of qdmod's time (target <= 30%)")
    print(f"QD-score   pyribs {raw[:, 1].mean():.1f} +- {raw[:, 1].std():.1f}   "
          f"qdmod {ours[:, 1].mean():.1f} +- {ours[:, 1].std():.1f}")
    print(f"coverage   pyribs {raw[:, 2].mean():.4f} +- {raw[:, 2].std():.4f}   "
          f"qdmod {ours[:, 2].mean():.4f} +- {ours[:, 2].std():.4f}")


if __name__ == "__main__":
    main()
