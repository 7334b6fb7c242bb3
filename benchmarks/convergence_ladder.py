"""Whether a robot's fitness disagreement with the strict reference is non-convergence or chaos.

The study behind ``qdmod audit``'s ladder (:func:`qdmod.robots.audit.ladder`) of
finer numerics. This replays robots on a ladder
of ever stricter settings (the audited physics, ``strict()``, ``strict().strict()``) from
the same starts and prints, per robot and rung, the median fitness and the spread
(largest minus smallest) over the starts. If the fitness were decided by an unconverged
solver, the medians would settle as the settings get stricter; if the gait is chaotic,
the rungs disagree with each other as much as the first two do, and the spread over
the audit's starts 1 mm apart is as large as the disagreement.

Usage::

    python -m benchmarks.convergence_ladder AUDIT_CSV [--physics LABEL] [--all]

``AUDIT_CSV`` is an audit table of ``benchmarks/physics_study.py`` (one per
candidate, with genomes); its numerics-sensitive robots are replayed (all
elites with ``--all``) under the candidate ``LABEL`` of the study.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.physics_study import CANDIDATES
from qdmod.robots.audit import AUDIT_STARTS, audit_starts, from_starts
from qdmod.robots.encoding import from_json
from qdmod.robots.simulation import World


def main() -> None:
    """Replays the robots on the ladder and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("audits", type=Path)
    parser.add_argument("--physics", default="200 it, cone, anchors", choices=list(CANDIDATES))
    parser.add_argument("--all", action="store_true", help="every elite, not only the rejected")
    parser.add_argument("--sim-seconds", type=float, default=8.0,
                        help="measured time (s): the elites' own runs' (the study: 8)")
    parser.add_argument("--out", type=Path, default=None, help="write the table as CSV")
    args = parser.parse_args()
    table = pd.read_csv(args.audits)
    robots = table[table["source"] == "elite"]
    if not args.all:
        robots = robots[robots["numerics_sensitive"].astype(bool)]
    base = CANDIDATES[args.physics]
    ladder = {"audited": base, "strict": base.strict(), "strict x2": base.strict().strict()}
    print(f"{len(robots)} robots of {args.audits} under {args.physics!r}; medians and "
          f"spreads (m) over {AUDIT_STARTS} starts 1 mm apart, {args.sim_seconds:g} + 2 s")
    rows = []
    worlds = {name: World("flat", physics=physics) for name, physics in ladder.items()}
    try:
        for robot in robots.itertuples():
            morphology = from_json(robot.genome)
            row = {"run": robot.run, "modules": robot.modules, "recorded": robot.fitness}
            for name, world in worlds.items():
                fitness = np.array([r.fitness for r in
                                    from_starts(world, morphology, args.sim_seconds, 2.0,
                                                audit_starts(morphology))])
                row[f"{name} median"] = float(np.median(fitness))
                row[f"{name} spread"] = float(np.ptp(fitness))
            rows.append(row)
            print(pd.DataFrame([row]).round(4).to_string(index=False, header=len(rows) == 1),
                  flush=True)
    finally:
        for world in worlds.values():
            world.close()
    frame = pd.DataFrame(rows)
    first = (frame["audited median"] - frame["strict median"]).abs()
    second = (frame["strict median"] - frame["strict x2 median"]).abs()
    print(f"median |audited - strict| = {first.median():.4f} m, "
          f"median |strict - strict x2| = {second.median():.4f} m, "
          f"median spread over starts (audited) = {frame['audited spread'].median():.4f} m")
    if args.out is not None:
        frame.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
