"""Cost of evaluating modular robots: wall time, physics step, reset and Python overhead.

For each terrain, random robots that *realise* 2 modules with 1 servo, 5 with 2, 10
with 5 and 20 with 10 (random growth, each module of random kind, rotation and
controller at a random free site, kept only if it is realised) are evaluated with
:func:`qdmod.robots.simulation.simulate` (2 s warm-up + ``--sim-seconds``), under
qdmod's default physics settings. For every robot the script measures:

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

Usage::

    python benchmarks/bench_robot_eval.py [--robots 10] [--sim-seconds 20] [--repeat 2]
        [--terrains flat wall ripple] [--cases 2/1 5/2 10/5 20/10] [--seed 0]

Targets (one core): 10-module / 5-servo robots at most 80 us per step on flat ground,
120 on wall and ripple; reset under 10 ms; overhead under 10 %.

The measuring code is ``qdmod.bench.perf.robot_eval``; ``qdmod bench perf --only robot``
measures the same in the suite's table. The study behind the physics settings is
``benchmarks/bench_physics_study.py``.
"""

from __future__ import annotations

import argparse

from qdmod.bench.perf.random_robots import CASES
from qdmod.bench.perf.robot_eval import robot_eval_rows
from qdmod.robots.physics import DEFAULT_PHYSICS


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
