"""Cost of evaluating modular robots: wall time, physics step, reset and Python overhead.

For every robot (see :func:`robot_eval_rows`):

* ``eval_s``: the whole evaluation by :func:`qdmod.robots.simulation.simulate`
  (realise, build, warm-up and measured steps, checks, removal);
* ``us_per_step``: the time spent inside ``stepSimulation`` during that same
  evaluation, per step (``pybullet.stepSimulation`` is wrapped in a timer while it
  runs, so the bare physics and the whole evaluation come from one run with the same
  motion, and a noisy neighbour cannot skew their ratio);
* ``reset_ms``: building the robot and removing it again (``World.add`` + ``remove``);
* ``overhead``: the whole evaluation against its bare ``stepSimulation`` calls,
  ``eval / (steps * us_per_step) - 1`` summed over the robots of a row: everything
  Python adds, the per-step motor-control call and the timer wrapper included.

Each robot's figures come from the fastest of ``repeat`` evaluations. Every figure is
for one core: PyBullet is single-threaded.

Usage::

    python -m benchmarks.robot_eval [--robots 10] [--sim-seconds 20] [--repeat 2]
        [--terrains flat wall ripple] [--cases 2/1 5/2 10/5 20/10] [--seed 0]

For each terrain it evaluates random robots that *realise* 2 modules with 1 servo, 5
with 2, 10 with 5 and 20 with 10 (random growth, each module of random kind, rotation
and controller at a random free site, kept only if it is realised), 2 s warm-up +
``--sim-seconds``, under qdmod's default physics settings. Targets (one core):
10-module / 5-servo robots at most 80 us per step on flat ground, 120 on wall and
ripple; reset under 10 ms; overhead under 10 %. ``qdmod bench perf --only robot``
measures the same in the suite's table; the study behind the physics settings is
:mod:`benchmarks.physics_study`.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import pandas as pd

from benchmarks.measurement import Measurement, at_most
from benchmarks.random_robots import CASES, TARGET_CASE, case_robots
from qdmod.optional import optional_import
from qdmod.robots.morphology import Morphology
from qdmod.robots.physics import DEFAULT_PHYSICS, Physics
from qdmod.robots.simulation import SimulationResult, World, simulate

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p

#: Targets (one core): microseconds per physics step of 10-module / 5-servo robots
#: per terrain, reset time (ms) and Python overhead (fraction).
US_PER_STEP_TARGET = {"flat": 80.0, "wall": 120.0, "ripple": 120.0}
RESET_MS_TARGET = 10.0
OVERHEAD_TARGET = 0.10


@dataclass
class Timing:
    """Timings of one robot.

    Attributes
    ----------
    counts : tuple of int
        Realised (Rect, Servo) module counts.
    steps : int
        Physics steps of one evaluation.
    eval_s, step_s, reset_s : float
        Seconds of the whole evaluation, of its ``stepSimulation`` calls, and of one
        build + removal.
    """

    counts: tuple[int, int]
    steps: int
    eval_s: float
    step_s: float
    reset_s: float


def timed_simulate(world: World, morphology: Morphology,
                   sim_seconds: float) -> tuple[float, float, SimulationResult]:
    """One evaluation, timed whole and inside ``stepSimulation``.

    Parameters
    ----------
    world : World
        The world to simulate in.
    morphology : Morphology
        The robot.
    sim_seconds : float
        Measured duration (s), after the default 2 s warm-up.

    Returns
    -------
    tuple
        ``(wall seconds, seconds inside stepSimulation, result)``.
    """
    real, clock = p.stepSimulation, time.perf_counter
    inside = 0.0

    def step(client: int) -> None:
        nonlocal inside
        start = clock()
        real(client)
        inside += clock() - start

    p.stepSimulation = step          # simulate() looks it up when it starts
    try:
        start = clock()
        result = simulate(world, morphology, sim_seconds=sim_seconds)
        wall = clock() - start
    finally:
        p.stepSimulation = real
    return wall, inside, result


def time_robot(world: World, morphology: Morphology, sim_seconds: float,
               repeat: int) -> Timing:
    """Timings of one robot, from its fastest of ``repeat`` evaluations.

    Parameters
    ----------
    world : World
        The world to simulate in.
    morphology : Morphology
        The robot.
    sim_seconds : float
        Measured duration (s).
    repeat : int
        Evaluations (each followed by five timed build + removal cycles).

    Returns
    -------
    Timing
    """
    best = (math.inf, math.inf)
    reset_s = math.inf
    for _ in range(repeat):
        wall, inside, result = timed_simulate(world, morphology, sim_seconds)
        best = min(best, (wall, inside))
        for _ in range(5):
            start = time.perf_counter()
            world.add(morphology).remove()
            reset_s = min(reset_s, time.perf_counter() - start)
    return Timing(result.descriptors, result.info["steps"], best[0], best[1], reset_s)


def summarise(terrain: str, case: str, timings: Sequence[Timing]) -> dict:
    """One row of the timing table: medians over the robots of one terrain and case.

    Parameters
    ----------
    terrain, case : str
        The row's terrain and case label.
    timings : sequence of Timing
        One per robot.

    Returns
    -------
    dict
        ``terrain``, ``case``, ``robots``, ``rects``, ``servos`` (mean realised counts),
        ``eval_s``, ``us_per_step``, ``reset_ms`` (medians) and ``overhead`` (fraction).
    """
    med = statistics.median
    return {
        "terrain": terrain,
        "case": case,
        "robots": len(timings),
        "rects": statistics.mean(t.counts[0] for t in timings),
        "servos": statistics.mean(t.counts[1] for t in timings),
        "eval_s": med(t.eval_s for t in timings),
        "us_per_step": med(t.step_s / t.steps * 1e6 for t in timings),
        "reset_ms": med(t.reset_s for t in timings) * 1e3,
        "overhead": sum(t.eval_s for t in timings) / sum(t.step_s for t in timings) - 1,
    }


def robot_eval_rows(terrains: Sequence[str] = ("flat", "wall", "ripple"),
                    cases: Sequence[str] = tuple(CASES),
                    robots: int = 10, sim_seconds: float = 20.0, repeat: int = 2,
                    seed: int = 0, physics: Physics = DEFAULT_PHYSICS
                    ) -> Iterator[dict]:
    """The timing table, one row per terrain and robot case, as each is measured.

    Parameters
    ----------
    terrains : sequence of str
        Terrains, one World each.
    cases : sequence of str
        Keys of :data:`benchmarks.random_robots.CASES`: "modules/servos" as
        realised ("2/1", "5/2", "10/5", "20/10").
    robots : int
        Random robots per case (the same on every terrain).
    sim_seconds : float
        Measured duration of each evaluation (s), after a 2 s warm-up.
    repeat : int
        Each robot's figures are from the fastest of this many evaluations.
    seed : int
        Seed of the random robots.
    physics : Physics
        The Worlds' simulator settings.

    Yields
    ------
    dict
        The rows of :func:`summarise`, plus ``sim_seconds``, ``repeat`` and
        ``solver_iterations``.
    """
    robot_sets = case_robots(list(cases), robots, seed)
    for terrain in terrains:
        world = World(terrain, physics=physics)
        try:
            for case, morphologies in robot_sets.items():
                timings = [time_robot(world, m, sim_seconds, repeat) for m in morphologies]
                yield {**summarise(terrain, case, timings), "sim_seconds": sim_seconds,
                       "repeat": repeat, "solver_iterations": physics.solver_iterations}
        finally:
            world.close()


def robot_eval_table(**kwargs: object) -> pd.DataFrame:
    """:func:`robot_eval_rows` as a DataFrame (same keyword arguments).

    Returns
    -------
    pandas.DataFrame
        One row per terrain and robot case.
    """
    return pd.DataFrame(list(robot_eval_rows(**kwargs)))


def robot_eval_measurements(rows: Sequence[dict]) -> list[Measurement]:
    """The performance-table rows of :func:`robot_eval_rows`: four per terrain and case.

    The targets apply to the 10-module / 5-servo robots.

    Parameters
    ----------
    rows : sequence of dict
        As yielded by :func:`robot_eval_rows`.

    Returns
    -------
    list of Measurement
        Evaluation wall time (s), physics step (µs/step), reset (ms) and Python overhead
        (%) of every row.
    """
    target_case = CASES[TARGET_CASE][0]
    out = []
    for row in rows:
        judged = row["case"] == target_case
        robots = f"{row['robots']} robot{'s' if row['robots'] != 1 else ''}"
        conditions = (f"{row['case']}, {row['terrain']} ({robots}, "
                      f"{row['sim_seconds']:g}+2 s simulated, best of {row['repeat']})")
        figures = (
            ("evaluation wall time", row["eval_s"], "s", None),
            ("physics step", row["us_per_step"], "µs/step",
             US_PER_STEP_TARGET.get(row["terrain"])),
            ("build + remove robot", row["reset_ms"], "ms", RESET_MS_TARGET),
            ("Python overhead over stepSimulation", 100 * row["overhead"], "%",
             100 * OVERHEAD_TARGET),
        )
        for what, value, unit, bound in figures:
            target = at_most(bound) if judged and bound is not None else None
            out.append(Measurement("robot", f"{what}: {conditions}", value, unit, target))
    return out

def run_table(args: argparse.Namespace) -> None:
    """Prints the timing table, a row as soon as it is measured."""
    header = (f"{'terrain':8s} {'case':32s} {'realised':>9s} {'eval s':>7s} {'us/step':>8s} "
              f"{'reset ms':>9s} {'overhead':>9s}")
    print(f"{args.robots} robots per row, {args.sim_seconds} s + 2 s warm-up, "
          f"best of {args.repeat}; medians over robots; {DEFAULT_PHYSICS.describe()}")
    print(header)
    print("-" * len(header))
    for row in robot_eval_rows(args.terrains, args.cases, args.robots, args.sim_seconds,
                               args.repeat, args.seed):
        print(f"{row['terrain']:8s} {row['case']:32s} {row['rects']:4.1f}/{row['servos']:4.1f} "
              f"{row['eval_s']:7.3f} {row['us_per_step']:8.1f} {row['reset_ms']:9.2f} "
              f"{row['overhead']:9.1%}", flush=True)


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, default=10, help="robots per row")
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=2, help="best of this many runs")
    parser.add_argument("--terrains", nargs="+", default=["flat", "wall", "ripple"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES),
                        help="random robots realising MODULES/SERVOS modules and servos")
    args = parser.parse_args()
    run_table(args)


if __name__ == "__main__":
    main()
