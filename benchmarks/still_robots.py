"""Random robots held still: how many creep more than 1 cm in 40 s once settled.

Every robot is a seeded random robot with servos (:func:`still_robot`: realised sizes
2 to 20 modules, 1 to ``modules - 1`` of them servos), simulated as its still copy
(:func:`qdmod.robots.audit.still`: every amplitude 0, the joints hold their offsets)
for :data:`STILL_SECONDS` after the audit's settling time
(:data:`qdmod.robots.audit.STILL_SETTLE_SECONDS`). The root's horizontal drift is
recorded 10, 20 and 40 s after settling; the requirement is under
:data:`CREEP_TOLERANCE` at 40 s for every robot.

Run ``python -m benchmarks.still_robots --still-robots 300`` (two worker processes),
or ``qdmod bench perf --only physics --still-robots 300``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.measurement import Measurement, at_most
from benchmarks.random_robots import realised_robot
from qdmod.checks import positive_int_argument
from qdmod.robots.audit import STILL_SETTLE_SECONDS, still
from qdmod.robots.morphology import Morphology
from qdmod.robots.physics import DEFAULT_PHYSICS, Physics
from qdmod.robots.simulation import World, simulate

#: Seconds measured after settling.
STILL_SECONDS = 40.0
#: Largest drift (m) of a still robot's root in :data:`STILL_SECONDS`.
CREEP_TOLERANCE = 0.01
#: Seconds after settling at which the drift is recorded (the last is the fitness).
MARKS = (10.0, 20.0, 40.0)
#: Default seed of the scan.
SEED = 2026

_worlds: dict[Physics, World] = {}


def still_robot(seed: int, index: int) -> tuple[int, int, Morphology]:
    """The ``index``-th robot of the scan of ``seed``: its size, servos and genome.

    Sizes cycle through 2..20 realised modules (``2 + index % 19``); the servo count is
    uniform in ``1..modules - 1``; each robot draws from its own stream
    ``[seed, index]``, so a robot does not depend on how many are scanned.

    Returns
    -------
    tuple
        ``(modules, servos, morphology)`` (the morphology with its moving controllers).
    """
    rng = np.random.default_rng([seed, index])
    modules = 2 + index % 19
    servos = int(rng.integers(1, modules))
    return modules, servos, realised_robot(rng, modules, servos)


def still_drift(world: World, morphology: Morphology) -> dict[str, Any]:
    """The drift of ``morphology``'s still copy at each of :data:`MARKS`.

    Returns
    -------
    dict
        ``status``, ``fitness`` (the drift at the last mark, as :func:`simulate` reports
        it) and ``drift_10s``, ``drift_20s``, ``drift_40s`` (m).
    """
    every = round(MARKS[0] / world.timestep)
    result = simulate(world, still(morphology), STILL_SECONDS, STILL_SETTLE_SECONDS,
                      record_every=every)
    row: dict[str, Any] = {"status": result.status, "fitness": result.fitness}
    trajectory = result.trajectory
    assert trajectory is not None
    start = round(STILL_SETTLE_SECONDS / MARKS[0])
    for mark in MARKS:
        k = start + round(mark / MARKS[0])
        if result.status == "ok" and k < len(trajectory.link_poses):
            shift = trajectory.link_poses[k, 0, :2] - trajectory.link_poses[start, 0, :2]
            row[f"drift_{mark:g}s"] = float(np.hypot(*shift))
        else:
            row[f"drift_{mark:g}s"] = float("nan")
    return row


def _scan_one(job: tuple[int, int, Physics]) -> dict[str, Any]:
    """One robot of the scan, in a worker (one World per physics per process)."""
    seed, index, physics = job
    world = _worlds.get(physics)
    if world is None:
        world = _worlds[physics] = World("flat", physics=physics)
    modules, servos, morphology = still_robot(seed, index)
    return {"index": index, "modules": modules, "servos": servos,
            **still_drift(world, morphology)}


def still_scan(robots: int, seed: int = SEED, physics: Physics = DEFAULT_PHYSICS,
               workers: int = 2, progress: bool = False) -> pd.DataFrame:
    """The still drift of ``robots`` random robots with servos.

    Parameters
    ----------
    robots : int
        Robots scanned (indices ``0..robots - 1`` of :func:`still_robot`).
    seed : int
    physics : Physics
    workers : int
        Worker processes (1: in this process).
    progress : bool
        Print each robot over :data:`CREEP_TOLERANCE` to stderr as it is found.

    Returns
    -------
    pandas.DataFrame
        One row per robot: ``index``, ``modules``, ``servos`` and the columns of
        :func:`still_drift`.
    """
    jobs = [(seed, i, physics) for i in range(robots)]
    rows: Iterator[dict[str, Any]]
    if workers <= 1:
        rows = map(_scan_one, jobs)
        return pd.DataFrame(list(_report(rows, progress)))
    with ProcessPoolExecutor(workers) as pool:
        return pd.DataFrame(list(_report(pool.map(_scan_one, jobs, chunksize=2), progress)))


def _report(rows: Iterator[dict[str, Any]], progress: bool) -> Iterator[dict[str, Any]]:
    for row in rows:
        if progress and not row["fitness"] < CREEP_TOLERANCE:
            print(f"creeper: {row}", file=sys.stderr, flush=True)
        yield row


def creepers(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of :func:`still_scan` at or over :data:`CREEP_TOLERANCE` (or unstable)."""
    return table[~(table["fitness"] < CREEP_TOLERANCE)]


def still_measurements(table: pd.DataFrame, physics: Physics = DEFAULT_PHYSICS
                       ) -> list[Measurement]:
    """The performance-table rows of :func:`still_scan`.

    Returns
    -------
    list of Measurement
        The number of robots drifting 1 cm or more in 40 s (target 0) and the worst drift
        (target: under 1 cm).
    """
    what = (f"still random robots, {STILL_SETTLE_SECONDS:g} s settle + {STILL_SECONDS:g} s "
            f"({len(table)} robots, {physics.solver_iterations} iterations)")
    return [
        Measurement("physics", f"robots drifting >= {1e3 * CREEP_TOLERANCE:g} mm: {what}",
                    float(len(creepers(table))), "robots", at_most(0)),
        Measurement("physics", f"worst still drift in {STILL_SECONDS:g} s: {what}",
                    1e3 * float(table["fitness"].max()), "mm",
                    at_most(1e3 * CREEP_TOLERANCE)),
    ]


def summary(table: pd.DataFrame) -> str:
    """The scan's figures as printed by ``main``."""
    over = creepers(table)
    lines = [f"{len(table)} still robots, {STILL_SETTLE_SECONDS:g} s settle: "
             f"{len(over)} drift >= {1e3 * CREEP_TOLERANCE:g} mm in {STILL_SECONDS:g} s; "
             f"worst {1e3 * table['fitness'].max():.2f} mm; "
             f"median {1e3 * table['fitness'].median():.4f} mm"]
    columns = ["index", "modules", "servos", *(f"drift_{m:g}s" for m in MARKS)]
    if len(over):
        shown = over[columns].copy()
        for m in MARKS:
            shown[f"drift_{m:g}s"] = (1e3 * shown[f"drift_{m:g}s"]).round(2)
        lines.append("over the tolerance (drift in mm):")
        lines.append(shown.to_string(index=False))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Runs the scan and prints the count of creepers and the worst drift."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--still-robots", type=positive_int_argument, default=300)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--workers", type=positive_int_argument, default=2)
    parser.add_argument("--out", default=None, help="also write the table to this CSV")
    args = parser.parse_args(argv)
    table = still_scan(args.still_robots, args.seed, workers=args.workers, progress=True)
    if args.out:
        table.to_csv(args.out, index=False)
    print(summary(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
