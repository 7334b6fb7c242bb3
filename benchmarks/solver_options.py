"""PyBullet's other solver options against qdmod 0.1's gliders: whether they stop the glide.

The elites that qdmod 0.1's physics let glide (``tests/robots/data/legacy_elites.json``) are
made still (every controller amplitude 0) and simulated for 20 s after a 10 s settle
under each option, on top of qdmod's self-collision at a given number of solver
iterations. Printed per option: the worst still drift (mm), how many of the robots
drift more than 1 cm, and the evaluation wall time relative to no option. Options
(``pybullet.setPhysicsEngineParameter`` unless noted):

* ``useSplitImpulse=1`` (Bullet's multibody solver ignores it: the split branch of
  ``btMultiBodyConstraintSolver::setupMultiBodyContactConstraint`` is commented out);
* ``globalCFM`` 1e-3 and 1e-2 (softer contacts, better conditioned);
* ``constraintSolverType`` MLCP with Dantzig or PGS;
* ``numNonContactInnerIterations=4`` (the motors and limits solved four times per
  iteration);
* cone friction, friction anchors (``changeDynamics(frictionAnchor=1)``, through
  ``Physics``).

Usage::

    python -m benchmarks.solver_options [--iterations 50 100]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.physics_study import candidate
from qdmod.optional import optional_import
from qdmod.robots.audit import STILL_SECONDS, STILL_SETTLE_SECONDS, still
from qdmod.robots.encoding import from_json
from qdmod.robots.simulation import World, simulate

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p

GLIDERS = Path(__file__).resolve().parents[1] / "tests" / "data" / "legacy_elites.json"

#: Option label -> (Physics changes, engine parameters).
OPTIONS: dict[str, tuple[dict, dict]] = {
    "none": ({}, {}),
    "split impulse": ({}, {"useSplitImpulse": 1}),
    "global CFM 1e-3": ({}, {"globalCFM": 1e-3}),
    "global CFM 1e-2": ({}, {"globalCFM": 1e-2}),
    "MLCP, Dantzig": ({}, {"constraintSolverType": p.CONSTRAINT_SOLVER_LCP_DANTZIG}),
    "MLCP, PGS": ({}, {"constraintSolverType": p.CONSTRAINT_SOLVER_LCP_PGS}),
    "4 non-contact inner iterations": ({}, {"numNonContactInnerIterations": 4}),
    "cone friction": ({"cone_friction": True}, {}),
    "friction anchors": ({"friction_anchors": True}, {}),
}


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--iterations", type=int, nargs="+", default=[50, 100])
    args = parser.parse_args()
    robots = [still(from_json(json.dumps(r["genome"])))
              for r in json.loads(GLIDERS.read_text())["robots"]]
    print(f"{len(robots)} still gliders of qdmod 0.1, {STILL_SETTLE_SECONDS:g} s settle + "
          f"{STILL_SECONDS:g} s measured")
    print(f"{'iterations':>10s}  {'option':32s} {'worst mm':>9s} {'> 1 cm':>7s} {'time':>6s}")
    for iterations in args.iterations:
        base = None
        for label, (changes, engine) in OPTIONS.items():
            physics = replace(candidate(iterations), **changes)
            with World("flat", physics=physics) as world:
                if engine:
                    p.setPhysicsEngineParameter(**engine, physicsClientId=world.client)
                start = time.perf_counter()
                drift = np.array([simulate(world, m, STILL_SECONDS, STILL_SETTLE_SECONDS).fitness
                                  for m in robots])
                seconds = time.perf_counter() - start
            base = base or seconds
            print(f"{iterations:10d}  {label:32s} {1e3 * np.nanmax(drift):9.1f} "
                  f"{int((drift > 0.01).sum()):3d}/{len(drift):<3d} {seconds / base:5.2f}x",
                  flush=True)


if __name__ == "__main__":
    main()
