"""Cost of the surrogate robot task: per evaluation, and per run at the paper's sizes.

Prints the time per evaluation of random robots (the realisation and the formula) and
the wall time of one run of each strategy with the paper's batch and initial sizes,
with lineage, in one process.

Usage::

    python -m benchmarks.surrogate [--evaluations 10000] [--robots 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import qdmod
from qdmod.paper import paper_task
from qdmod.paper.scales import PAPER_STRATEGIES, SCALES
from qdmod.robots.surrogate import SurrogateLocomotion


def main() -> None:
    """Times the evaluations and the runs; prints one line each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument("--robots", type=int, default=2000)
    args = parser.parse_args()
    task = SurrogateLocomotion()
    rng = np.random.default_rng(0)
    genomes = np.array([task.representation.random_one(rng) for _ in range(args.robots)],
                       dtype=object)
    start = time.perf_counter()
    task.evaluate(genomes)
    per = (time.perf_counter() - start) / args.robots
    print(f"surrogate evaluation: {1e3 * per:.2f} ms per random robot ({args.robots} robots)")
    paper = SCALES["paper"]
    for strategy, label in PAPER_STRATEGIES.items():
        run_task = paper_task(strategy, "surrogate-locomotion")
        start = time.perf_counter()
        result = qdmod.Optimizer(strategy, run_task, seed=1,
                                 strategy_params=paper.strategy_params(strategy)
                                 ).run(args.evaluations)
        seconds = time.perf_counter() - start
        print(f"{label}: {args.evaluations} evaluations with lineage in {seconds:.1f} s "
              f"({1e3 * seconds / args.evaluations:.2f} ms each), best fitness "
              f"{result.metrics['best_fitness'].iloc[-1]:.3f}", flush=True)


if __name__ == "__main__":
    main()
