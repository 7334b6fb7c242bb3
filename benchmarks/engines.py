"""The two engines side by side: microseconds per step on the same random robots.

For every robot of every case (random robots that *realise* the case's module and
servo counts, :mod:`benchmarks.random_robots`), one evaluation in each engine, the two
interleaved robot by robot so that a noisy neighbour slows both alike:

* ``pybullet_us``: :func:`qdmod.robots.simulation.simulate` under qdmod's default
  physics, its whole wall time (realise, build, steps, checks, removal) per step;
* ``mujoco_us``: :func:`qdmod.robots.mujoco_world.simulate` under the default MuJoCo
  settings, the same (its model compile included, and the speed cap computed in Python
  every step), per step;
* ``build_ms``: making one robot's MuJoCo model (``MujocoWorld.add``: realise, the
  collision plan's sweep, the MJCF text, MuJoCo's compile and data) and
  ``compile_ms``, MuJoCo's compile of the MJCF text alone;
* ``ratio``: ``pybullet_us / mujoco_us``, the median over the case's robots;
* ``fitness_pb`` / ``fitness_mj``: the two engines' fitness of the first robot, to show
  that the engines do *not* yet agree: the ratio is a cost, not a speed-up at equal
  fidelity (issue 28, items 2-3).

Each figure is the fastest of ``repeat`` evaluations; one core (both engines step on
one thread here).

Usage::

    python -m benchmarks.engines [--robots 3] [--sim-seconds 5] [--repeat 1]
        [--cases 2/1 5/2 10/5] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence

import pandas as pd

from benchmarks.measurement import Measurement, at_least
from benchmarks.random_robots import CASES, case_robots
from qdmod.robots.morphology import Morphology
from qdmod.robots.mujoco_model import compile_model
from qdmod.robots.mujoco_world import MujocoWorld
from qdmod.robots.mujoco_world import simulate as simulate_mujoco
from qdmod.robots.simulation import SimulationResult, World, simulate


def _fastest(run: Callable[[], SimulationResult], repeat: int) -> SimulationResult:
    """The result of ``run()`` with the least wall time of ``repeat`` calls."""
    results = [run() for _ in range(repeat)]
    return min(results, key=lambda r: r.info["wall_time"])


def engine_rows(robots: dict[str, list[Morphology]], sim_seconds: float = 5.0,
                warmup_seconds: float = 2.0, repeat: int = 1) -> pd.DataFrame:
    """One row per case: both engines' microseconds per step on the same robots.

    Parameters
    ----------
    robots : dict
        Case label -> morphologies (:func:`benchmarks.random_robots.case_robots`).
    sim_seconds, warmup_seconds : float
        Measured and warm-up durations of every evaluation (s).
    repeat : int
        Evaluations per robot and engine; the fastest counts.

    Returns
    -------
    pandas.DataFrame
        Columns ``case``, ``robots``, ``pybullet_us``, ``mujoco_us`` (medians over the
        robots), ``ratio`` (median of the per-robot ratios), ``build_ms`` and
        ``compile_ms`` (medians),
        ``fitness_pb``, ``fitness_mj`` (first robot), ``unstable`` (either engine).
    """
    rows = []
    with World("flat") as bullet:
        mj = MujocoWorld("flat")
        for case, genomes in robots.items():
            pb_us, mj_us, ratios, builds, compiles, fitness = [], [], [], [], [], []
            unstable = 0
            for genome in genomes:
                ours = _fastest(lambda g=genome: simulate(bullet, g, sim_seconds,
                                                          warmup_seconds), repeat)
                theirs = _fastest(lambda g=genome: simulate_mujoco(mj, g, sim_seconds,
                                                                   warmup_seconds), repeat)
                start = time.perf_counter()
                xml = mj.add(genome).built.xml
                builds.append(1e3 * (time.perf_counter() - start))
                start = time.perf_counter()
                compile_model(xml)
                compiles.append(1e3 * (time.perf_counter() - start))
                a = 1e6 * ours.info["wall_time"] / max(ours.info["steps"], 1)
                b = 1e6 * theirs.info["wall_time"] / max(theirs.info["steps"], 1)
                pb_us.append(a)
                mj_us.append(b)
                ratios.append(a / b)
                fitness.append((ours.fitness, theirs.fitness))
                unstable += ours.status != "ok" or theirs.status != "ok"
            rows.append({"case": case, "robots": len(genomes),
                         "pybullet_us": statistics.median(pb_us),
                         "mujoco_us": statistics.median(mj_us),
                         "ratio": statistics.median(ratios),
                         "build_ms": statistics.median(builds),
                         "compile_ms": statistics.median(compiles),
                         "fitness_pb": fitness[0][0], "fitness_mj": fitness[0][1],
                         "unstable": unstable})
    return pd.DataFrame(rows)


#: The robot size the speed target is judged at, and the target (PyBullet / MuJoCo).
TARGET_CASE = "10/5"
SPEEDUP_TARGET = 5.0


def engine_measurements(table: pd.DataFrame, sim_seconds: float) -> list[Measurement]:
    """The performance-table rows of :func:`engine_rows`: three per robot size.

    Per case, each engine's µs per 1/240 s step (whole evaluation wall time, model build
    included) and their ratio, judged at :data:`TARGET_CASE` against
    :data:`SPEEDUP_TARGET`. Both engines run their default settings: PyBullet's
    :data:`~qdmod.robots.physics.DEFAULT_PHYSICS`, MuJoCo's
    :data:`~qdmod.robots.mujoco_physics.DEFAULT_MUJOCO_PHYSICS` (the settings the
    MuJoCo study, ``benchmarks/results/mujoco-study``, chose).
    """
    out = []
    for row in table.to_dict("records"):
        what = (f"{row['case']}, flat, {row['robots']} robots, "
                f"{sim_seconds:g}+2 s, the same robots in both engines, interleaved")
        out.append(Measurement("engines", f"PyBullet physics step: {what}",
                               row["pybullet_us"], "µs/step"))
        out.append(Measurement("engines", f"MuJoCo physics step: {what}",
                               row["mujoco_us"], "µs/step"))
        judged = row["case"] == CASES[TARGET_CASE][0]
        target = at_least(SPEEDUP_TARGET) if judged else None
        out.append(Measurement("engines", f"PyBullet / MuJoCo time per evaluation: {what}",
                               row["ratio"], "x", target))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Prints the side-by-side table."""
    parser = argparse.ArgumentParser(description=__doc__.partition("\n")[0])
    parser.add_argument("--robots", type=int, default=3)
    parser.add_argument("--sim-seconds", type=float, default=5.0)
    parser.add_argument("--warmup-seconds", type=float, default=2.0)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--cases", nargs="+", default=["2/1", "5/2", "10/5"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    robots = case_robots(args.cases, args.robots, args.seed)
    table = engine_rows(robots, args.sim_seconds, args.warmup_seconds, args.repeat)
    with pd.option_context("display.width", 200, "display.float_format", "{:.3g}".format):
        print(table.to_string(index=False))
    print("µs per 1/240 s step incl. Python, one core; the engines' fitness differs: "
          "a cost ratio, not a speed-up at equal fidelity (issue 28, items 2-3)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
