"""A robust fitness in MuJoCo: its k starts on one compiled model, or one model each.

The same random robots (the paper's initialisation, seeded) are evaluated with
``Locomotion(engine="mujoco", samples=k)`` in two ways, interleaved robot by robot in one
process so that the machine's load falls on both alike:

* **shared**: the task's own evaluation, whose k starts reuse one compiled model
  (:meth:`qdmod.robots.mujoco_world.MujocoWorld.reused`);
* **one model per start**: the same k simulations with the world's reused model
  dropped before each, so every start realises the genome, writes its MJCF and
  compiles it again (what every start cost before models were shared).

Both put the robot at each start on a model compiled at the nominal start, so their
fitness must be the same bits: the benchmark checks that (fidelity held equal) and
prints the CPU time per robot of each and their ratio::

    python -m benchmarks.mujoco_shared_model [--robots 30] [--samples 3] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from qdmod.individuals import object_array
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.mujoco_world import MujocoWorld
from qdmod.robots.mujoco_world import simulate as simulate_mujoco

#: The seed of the random robots.
SEED = 2029


def one_model_per_start(task: Locomotion, genome: object) -> list[float]:
    """The k starts' fitness, each start compiling its own model."""
    world = task.world
    assert isinstance(world, MujocoWorld)
    fitness = []
    for start in task.starts(genome):  # type: ignore[arg-type]
        world.close()  # forget the reused model: realise, write and compile again
        result = simulate_mujoco(world, genome, task.sim_seconds,  # type: ignore[arg-type]
                                 task.warmup_seconds, start=start)
        fitness.append(result.fitness)
    return fitness


def main(argv: list[str] | None = None) -> int:
    """Times both ways on the same robots and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=30)
    parser.add_argument("--samples", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--terrain", default="flat")
    args = parser.parse_args(argv)
    task = Locomotion(engine="mujoco", samples=args.samples, terrain=args.terrain)
    rng = np.random.default_rng(SEED)
    genomes = [task.representation.random_one(rng) for _ in range(args.robots)]
    task.evaluate(object_array(genomes[:1]))  # MuJoCo's import and the world, untimed
    times = {"shared": 0.0, "one model per start": 0.0}
    differing = 0
    for repeat in range(args.repeats):
        for i, genome in enumerate(genomes):
            order = ["shared", "one model per start"]
            if (i + repeat) % 2:
                order.reverse()
            values = {}
            for way in order:
                start = time.process_time()
                if way == "shared":
                    ev = task.evaluate(object_array([genome]))
                    values[way] = list(ev.info["fitness_samples"][0])
                else:
                    values[way] = one_model_per_start(task, genome)
                times[way] += time.process_time() - start
            a, b = np.array(values["shared"]), np.array(values["one model per start"])
            differing += int(not np.array_equal(a, b, equal_nan=True))
    evaluations = args.robots * args.repeats
    per = {way: 1e3 * t / evaluations for way, t in times.items()}
    print(f"{args.robots} random robots x {args.repeats} repeats, {args.samples} starts each, "
          f"{args.terrain} terrain, {task.sim_seconds:g} + {task.warmup_seconds:g} s")
    for way, ms in per.items():
        print(f"{way:<22} {ms:8.1f} ms CPU per robot")
    print(f"{'speed-up':<22} {per['one model per start'] / per['shared']:8.3f}x")
    print(f"{'robots whose fitness differs':<30} {differing} of {evaluations} "
          "(0: the same bits)")
    return 0 if differing == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
