"""Solver iteration counts compared on the physics promises and on cost (flat ground).

For each count: microseconds per step of 10-module / 5-servo robots, resting
penetration of a lone Rect, joint-limit overshoot of a servo driven into its limit,
the distance of the two-servo walker of the tests, and the fitness of random robots,
with its rank correlation to 50 and 100 iterations. The correlation of 50 against 100
iterations is the noise floor: these robots are chaotic, so any change of the solver
reorders their fitnesses a little.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence

import numpy as np
import pandas as pd
import pybullet as p

from qdmod.bench.perf.random_robots import random_tree, ten_five
from qdmod.bench.perf.robot_eval import time_robot
from qdmod.robots.controller import WaveController
from qdmod.robots.modules import RECT_SIZE
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.simulation import World, simulate


def walker() -> Morphology:
    """The two-servo walker of tests/test_robot_physics.py.

    Returns
    -------
    Morphology
    """
    def leg(phase: float) -> Module:
        return Module("servo", rotation=1, controller=WaveController(0.5, 2.0, phase, -0.5),
                      children={"front": Module("rect")})

    return Morphology(Module("rect", children={"front": leg(0.0), "back": leg(1.5 * np.pi)}))


def limit_overshoot(world: World) -> float:
    """Worst excess over the joint limit of a servo driven into it at full speed.

    Parameters
    ----------
    world : World

    Returns
    -------
    float
        Radians beyond the 1.57 rad limit, over one second.
    """
    arm = Morphology(Module("rect", children={
        "front": Module("servo", 0, WaveController(0.0), {"front": Module("rect")})}))
    robot = world.add(arm)
    p.setJointMotorControl2(robot.body, 0, p.VELOCITY_CONTROL, targetVelocity=6.2, force=1.8,
                            physicsClientId=world.client)
    worst = 0.0
    for _ in range(240):
        robot.step()
        worst = max(worst, robot.joint_positions()[0] - 1.57)
    robot.remove()
    return worst


def sinking(world: World) -> float:
    """Penetration of a lone Rect into the ground after 2 s.

    Parameters
    ----------
    world : World

    Returns
    -------
    float
        Metres below its resting height.
    """
    robot = world.add(Morphology())
    for _ in range(480):
        robot.step()
    depth = world.terrain.spawn_height + RECT_SIZE / 2 - robot.root_pose()[0][2]
    robot.remove()
    return depth


def solver_study_rows(robots: int = 5, study_robots: int = 60, sim_seconds: float = 20.0,
                      repeat: int = 2, seed: int = 0,
                      counts: Sequence[int] = (100, 50, 30, 20, 10)) -> pd.DataFrame:
    """The solver study on flat ground, one row per iteration count.

    Parameters
    ----------
    robots : int
        10-module / 5-servo robots timed for the cost.
    study_robots : int
        Random robots of 5 to 20 modules whose fitnesses are compared.
    sim_seconds : float
        Measured duration of each evaluation (s).
    repeat : int
        The cost is from the fastest of this many evaluations.
    seed : int
        Seed of the random robots.
    counts : sequence of int
        Iteration counts; must include 50 and 100 (the references of the correlations).

    Returns
    -------
    pandas.DataFrame
        ``iterations``, ``us_per_step``, ``sinking_m``, ``limit_over_rad``,
        ``walker_m``, ``mean_fitness``, ``q90_fitness``, ``corr_50``, ``corr_100``.
    """
    from scipy.stats import spearmanr

    if not {50, 100} <= set(counts):
        raise ValueError(f"counts must include 50 and 100, got {list(counts)}")
    rng = np.random.default_rng(seed)
    study = [random_tree(rng, int(rng.integers(5, 21))) for _ in range(study_robots)]
    cost_robots = [ten_five(rng) for _ in range(robots)]
    measured = {}
    for iterations in counts:
        world = World("flat", solver_iterations=iterations)
        timings = [time_robot(world, m, sim_seconds, repeat) for m in cost_robots]
        fits = np.array([simulate(world, m, sim_seconds=sim_seconds).fitness for m in study])
        measured[iterations] = {
            "iterations": iterations,
            "us_per_step": statistics.median(t.step_s / t.steps * 1e6 for t in timings),
            "sinking_m": sinking(world),
            "limit_over_rad": limit_overshoot(world),
            "walker_m": simulate(world, walker(), sim_seconds=sim_seconds).fitness,
            "fitness": fits,
        }
        world.close()
    rows = []
    for iterations in counts:
        row = dict(measured[iterations])
        fits = row.pop("fitness")
        rows.append({**row, "mean_fitness": fits.mean(),
                     "q90_fitness": np.quantile(fits, 0.9),
                     "corr_50": spearmanr(fits, measured[50]["fitness"]).statistic,
                     "corr_100": spearmanr(fits, measured[100]["fitness"]).statistic})
    return pd.DataFrame(rows)
