"""The exploit test's converged check, per candidate physics of the study.

``tests/robots/test_robot_exploits.py`` checks that the 10 best robots of a short MAP-Elites
run (seed 3, 240 evaluations of 3 + 1 s) have converged fitness: the median over five
starts 0.1 mm apart within 10 % (or 2 cm) of the same under ``Physics.strict()``. This
evolves that run under each candidate of ``benchmarks/physics_study.py`` and prints
how many of its elites pass, with the spread of their fitness over the five starts.

Usage::

    python -m benchmarks.short_run_converged [--candidates LABEL ...]
"""

from __future__ import annotations

import argparse

import numpy as np

import qdmod
from benchmarks.physics_study import CANDIDATES
from qdmod.paper import paper_task
from qdmod.robots.audit import audit_starts, converged, from_starts
from qdmod.robots.simulation import World


def main() -> None:
    """Evolves and checks the short run under each candidate; prints one line each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", nargs="+", default=list(CANDIDATES)[1:],
                        choices=list(CANDIDATES))
    args = parser.parse_args()
    print("candidate: elites converged, median spread over starts (m), most spread (m)")
    for label in args.candidates:
        task = paper_task("map-elites", sim_seconds=3.0, warmup_seconds=1.0,
                          physics=CANDIDATES[label])
        with qdmod.Optimizer("map-elites", task, seed=3, workers=2, lineage=False,
                             strategy_params={"batch_size": 20, "init_size": 40}) as opt:
            population = opt.run(evaluations=240).population
        best = population[population["status"] == "ok"].nlargest(10, "fitness")
        passed, spreads = 0, []
        with World("flat", physics=task.physics) as chosen, \
                World("flat", physics=task.physics.strict()) as reference:
            for genome in best["genome"]:
                starts = audit_starts(genome)
                own = [r.fitness for r in from_starts(chosen, genome, 3.0, 1.0, starts)]
                strict = [r.fitness for r in from_starts(reference, genome, 3.0, 1.0, starts)]
                passed += converged(float(np.median(own)), float(np.median(strict)))
                spreads.append(float(np.ptp(own)))
        print(f"{label}: {passed}/{len(best)}, {np.median(spreads):.4f}, {max(spreads):.4f}",
              flush=True)


if __name__ == "__main__":
    main()
