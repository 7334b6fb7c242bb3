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

The measuring code is ``qdmod.bench.perf.robot_eval`` (the study:
``qdmod.bench.perf.solver_study``); ``qdmod bench perf --only robot`` measures the same
in the suite's table.
"""

from __future__ import annotations

import argparse

from qdmod.bench.perf.robot_eval import robot_eval_rows
from qdmod.bench.perf.solver_study import solver_study_rows
from qdmod.robots.simulation import SOLVER_ITERATIONS


def run_table(args: argparse.Namespace) -> None:
    """Prints the timing table, a row as soon as it is measured."""
    header = (f"{'terrain':8s} {'case':18s} {'realised':>9s} {'eval s':>7s} {'us/step':>8s} "
              f"{'reset ms':>9s} {'overhead':>9s}")
    print(f"{args.robots} robots per row, {args.sim_seconds} s + 2 s warm-up, "
          f"best of {args.repeat}; medians over robots; "
          f"{args.solver_iterations} solver iterations")
    print(header)
    print("-" * len(header))
    for row in robot_eval_rows(args.terrains, args.cases, args.robots, args.sim_seconds,
                               args.repeat, args.seed, args.solver_iterations):
        print(f"{row['terrain']:8s} {row['case']:18s} {row['rects']:4.1f}/{row['servos']:4.1f} "
              f"{row['eval_s']:7.3f} {row['us_per_step']:8.1f} {row['reset_ms']:9.2f} "
              f"{row['overhead']:9.1%}", flush=True)


def run_solver_study(args: argparse.Namespace) -> None:
    """Prints the comparison of solver iteration counts (flat ground)."""
    table = solver_study_rows(args.robots, args.study_robots, args.sim_seconds, args.repeat,
                              args.seed)
    print(f"{args.study_robots} random robots of 5 to 20 modules, {args.sim_seconds} s on "
          "flat ground")
    print(f"{'iterations':>10s} {'us/step':>8s} {'sinking m':>10s} {'limit over':>10s} "
          f"{'walker m':>9s} {'mean fit':>9s} {'q90 fit':>8s} {'corr/50':>8s} {'corr/100':>9s}")
    for row in table.itertuples():
        print(f"{row.iterations:10d} {row.us_per_step:8.1f} {row.sinking_m:10.2e} "
              f"{row.limit_over_rad:10.4f} {row.walker_m:9.3f} {row.mean_fitness:9.4f} "
              f"{row.q90_fitness:8.4f} {row.corr_50:8.3f} {row.corr_100:9.3f}")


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
