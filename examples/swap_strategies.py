"""Swap the three strategies on the modular-robot task: one word changes the algorithm.

MAP-Elites, NSGA-II and the generational GA run on the same robot task (flat ground)
with the same seed and budget; each gets the paper's representation parameters for its
strategy (`qdmod.paper.paper_task`). The script prints each run's final metrics.

    python examples/swap_strategies.py                              # 3 x 1000 robots, 2 processes
    QDMOD_EXAMPLE_BUDGET=smoke python examples/swap_strategies.py   # 3 x 40 short robots

The default budget evaluates 3 x 1000 robots for 20 s of simulated time each
(`make run` does 300 of them in about two minutes on two cores).
"""

from __future__ import annotations

import os

import qdmod
from qdmod.paper import paper_task

SMOKE = os.environ.get("QDMOD_EXAMPLE_BUDGET") == "smoke"
EVALUATIONS = 40 if SMOKE else 1_000
SIM_SECONDS, WARMUP_SECONDS = (0.5, 0.25) if SMOKE else (20.0, 2.0)  # the paper's: 20 s, 2 s
WORKERS = 1 if SMOKE else 2
SIZES = {"init_size": 20, "batch_size": 20} if SMOKE else {"init_size": 200, "batch_size": 100}


def main() -> None:
    for strategy in ("map-elites", "nsga2", "ga"):  # or the paper's "qdsa", "mofd", "sofo"
        task = paper_task(strategy, terrain="flat", sim_seconds=SIM_SECONDS,
                          warmup_seconds=WARMUP_SECONDS)
        with qdmod.Optimizer(strategy, task, seed=1, workers=WORKERS,
                             strategy_params=SIZES, lineage=False) as opt:
            result = opt.run(EVALUATIONS)
        last = result.metrics.iloc[-1]
        print(f"{strategy:<10}  best fitness {last.best_fitness:.4f} m  "
              f"coverage {last.coverage_reachable:.3f} of reachable cells  "
              f"QD-score {last.qd_score:.3f}")


if __name__ == "__main__":
    main()
