"""Cost of evaluating modular robots: wall time, physics step, reset and Python overhead.

For each terrain, random morphologies of 2, 5, 10 and 20 modules (random growth: each
module of random kind, rotation and controller at a random free site) and random
10-module robots with exactly 5 realised servos are evaluated with
:func:`qdmod.robots.simulation.simulate` (2 s warm-up + ``--sim-seconds``). For every
robot the script measures:

* ``eval s``: the whole evaluation (realise, build, warm-up and measured steps, checks,
  removal);
* ``us/step``: the time spent inside ``stepSimulation`` during that same evaluation,
  per step (``pybullet.stepSimulation`` is wrapped in a timer while the benchmark
  runs, so the bare physics and the whole evaluation come from one run, with the same
  motion, and a noisy neighbour cannot skew their ratio);
* ``reset ms``: building the robot and removing it again (``World.add`` + ``remove``);
* ``overhead``: the whole evaluation against its bare ``stepSimulation`` calls,
  ``eval / (steps * us/step) - 1`` summed over the robots of the row: everything
  Python adds, the per-step motor-control call and the timer wrapper included.

Each robot's figures come from the fastest of ``--repeat`` evaluations (the machine
may be shared). Every figure is for one core: PyBullet and this script are
single-threaded.

``--solver-study`` instead compares solver iteration counts on the physics promises
(resting penetration, joint-limit overshoot, the walker of the tests, fitness of random
robots against 50 iterations) and on cost.

Usage::

    python benchmarks/bench_robot_eval.py [--robots 5] [--sim-seconds 20] [--repeat 2]
        [--terrains flat wall ripple] [--cases 2 5 10 20 10/5] [--seed 0]
        [--solver-iterations 20]
        [--solver-study [--study-robots 60]]

Targets (one core): 10-module / 5-servo robots at most 80 us per step on flat ground,
120 on wall and ripple; reset under 10 ms; overhead under 10 %.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import dataclass

import numpy as np
import pybullet as p

from qdmod.robots.controller import BOUNDS, PARAMETERS, WaveController
from qdmod.robots.geometry import realise
from qdmod.robots.modules import RECT_SIZE
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.simulation import SOLVER_ITERATIONS, SimulationResult, World, simulate


def random_tree(rng: np.random.Generator, size: int,
                kinds: list[str] | None = None) -> Morphology:
    """Random growth to ``size`` modules; ``kinds`` fixes the non-root module types."""
    morphology = Morphology()
    if kinds is None:
        kinds = ["servo" if rng.random() < 0.5 else "rect" for _ in range(size - 1)]
    for kind in kinds:
        sites = morphology.sites()
        site = sites[rng.integers(len(sites))]
        controller = None
        if kind == "servo":
            controller = WaveController(*[rng.uniform(*BOUNDS[n]) for n in PARAMETERS])
        site.parent.children[site.face] = Module(kind, int(rng.integers(4)), controller)
    return morphology


def ten_five(rng: np.random.Generator) -> Morphology:
    """A random 10-module robot whose realisation has exactly 5 Rects and 5 servos."""
    while True:
        kinds = ["servo"] * 5 + ["rect"] * 4
        rng.shuffle(kinds)
        morphology = random_tree(rng, 10, kinds)
        if realise(morphology).counts == (5, 5):
            return morphology


@dataclass
class Timing:
    """Timings of one robot (seconds)."""

    counts: tuple[int, int]
    steps: int
    eval_s: float
    step_s: float
    reset_s: float


def timed_simulate(world: World, morphology: Morphology,
                   sim_seconds: float) -> tuple[float, float, SimulationResult]:
    """One evaluation: ``(wall time, time inside stepSimulation, result)``."""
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
    """Timings of one robot, from its fastest of ``repeat`` evaluations."""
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


def run_table(args: argparse.Namespace) -> None:
    """The timing table."""
    makers = {str(n): (f"{n} modules", lambda rng, n=n: random_tree(rng, n))
              for n in (2, 5, 10, 20)}
    makers["10/5"] = ("10 mod / 5 servos", ten_five)
    cases, robots = [], {}
    for index, (case, (name, make)) in enumerate(makers.items()):
        if case in args.cases:       # the same robots whichever cases are run
            rng = np.random.default_rng([args.seed, index])
            cases.append(name)
            robots[name] = [make(rng) for _ in range(args.robots)]
    header = (f"{'terrain':8s} {'case':18s} {'realised':>9s} {'eval s':>7s} {'us/step':>8s} "
              f"{'reset ms':>9s} {'overhead':>9s}")
    print(f"{args.robots} robots per row, {args.sim_seconds} s + 2 s warm-up, "
          f"best of {args.repeat}; medians over robots; "
          f"{args.solver_iterations} solver iterations")
    print(header)
    print("-" * len(header))
    for terrain in args.terrains:
        world = World(terrain, solver_iterations=args.solver_iterations)
        for name in cases:
            timings = [time_robot(world, m, args.sim_seconds, args.repeat)
                       for m in robots[name]]
            rects = statistics.mean(t.counts[0] for t in timings)
            servos = statistics.mean(t.counts[1] for t in timings)
            med = statistics.median
            overhead = sum(t.eval_s for t in timings) / sum(t.step_s for t in timings) - 1
            print(f"{terrain:8s} {name:18s} {rects:4.1f}/{servos:4.1f} "
                  f"{med(t.eval_s for t in timings):7.3f} "
                  f"{med(t.step_s / t.steps * 1e6 for t in timings):8.1f} "
                  f"{med(t.reset_s for t in timings) * 1e3:9.2f} {overhead:9.1%}", flush=True)
        world.close()


def walker() -> Morphology:
    """The two-servo walker of tests/test_robot_physics.py."""
    def leg(phase: float) -> Module:
        return Module("servo", rotation=1, controller=WaveController(0.5, 2.0, phase, -0.5),
                      children={"front": Module("rect")})

    return Morphology(Module("rect", children={"front": leg(0.0), "back": leg(1.5 * np.pi)}))


def limit_overshoot(world: World) -> float:
    """Worst excess over the joint limit of a servo driven into it at full speed (rad)."""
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
    """Penetration of a lone Rect into the ground after 2 s (m)."""
    robot = world.add(Morphology())
    for _ in range(480):
        robot.step()
    depth = world.terrain.spawn_height + RECT_SIZE / 2 - robot.root_pose()[0][2]
    robot.remove()
    return depth


def run_solver_study(args: argparse.Namespace) -> None:
    """Compares solver iteration counts on physics and cost (flat ground).

    The rank correlation of 50 against 100 iterations is the noise floor: these
    robots are chaotic, so any change of the solver reorders their fitnesses a little.
    """
    from scipy.stats import spearmanr

    rng = np.random.default_rng(args.seed)
    robots = [random_tree(rng, int(rng.integers(5, 21))) for _ in range(args.study_robots)]
    cost_robots = [ten_five(rng) for _ in range(args.robots)]
    counts = (100, 50, 30, 20, 10)
    rows = {}
    for iterations in counts:
        world = World("flat", solver_iterations=iterations)
        us = statistics.median(
            (t := time_robot(world, m, args.sim_seconds, args.repeat)).step_s / t.steps * 1e6
            for m in cost_robots)
        fits = np.array([simulate(world, m, sim_seconds=args.sim_seconds).fitness
                         for m in robots])
        walk = simulate(world, walker(), sim_seconds=args.sim_seconds).fitness
        rows[iterations] = (us, sinking(world), limit_overshoot(world), walk, fits)
        world.close()
    print(f"{len(robots)} random robots of 5 to 20 modules, {args.sim_seconds} s on flat ground")
    print(f"{'iterations':>10s} {'us/step':>8s} {'sinking m':>10s} {'limit over':>10s} "
          f"{'walker m':>9s} {'mean fit':>9s} {'q90 fit':>8s} {'corr/50':>8s} {'corr/100':>9s}")
    for iterations in counts:
        us, sink, over, walk, fits = rows[iterations]
        corr50 = spearmanr(fits, rows[50][4]).statistic
        corr100 = spearmanr(fits, rows[100][4]).statistic
        print(f"{iterations:10d} {us:8.1f} {sink:10.2e} {over:10.4f} {walk:9.3f} "
              f"{fits.mean():9.4f} {np.quantile(fits, 0.9):8.4f} {corr50:8.3f} "
              f"{corr100:9.3f}", flush=True)


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, default=5, help="robots per row")
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=2, help="best of this many runs")
    parser.add_argument("--terrains", nargs="+", default=["flat", "wall", "ripple"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", nargs="+", default=["2", "5", "10", "20", "10/5"],
                        choices=["2", "5", "10", "20", "10/5"],
                        help="random robots of this many modules; 10/5: 10 modules, 5 servos")
    parser.add_argument("--solver-iterations", type=int, default=SOLVER_ITERATIONS,
                        help="numSolverIterations of the Worlds (PyBullet's default is 50)")
    parser.add_argument("--solver-study", action="store_true",
                        help="compare solver iteration counts instead")
    parser.add_argument("--study-robots", type=int, default=60,
                        help="random robots for the fitness comparison of --solver-study")
    args = parser.parse_args()
    if args.solver_study:
        run_solver_study(args)
    else:
        run_table(args)


if __name__ == "__main__":
    main()
