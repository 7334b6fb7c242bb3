"""Cost of a checkpoint as data (JSON and arrays) beside the pickle it replaced.

For real runs (MAP-Elites on the 100-D sphere with a 100 x 100 grid, and each of the
three strategies on the robot surrogate, whose genomes are morphologies that a data
checkpoint stores as their JSON), it writes the run's checkpoint as qdmod does
(``qdmod.run.checkpoint_format.write_checkpoint`` of ``RunState.to_data()``) and as a protocol-5
pickle of ``RunState.to_dict()`` (the format before), then reads each back: the data
checkpoint through ``Optimizer.resume``'s path (``read_checkpoint`` and
``RunState.from_data``, which rebuilds the task and strategy), the pickle with
``pickle.load``. Same state, same disk, interleaved repeats; the medians are printed.

Usage::

    python -m benchmarks.checkpoint_cost [--repeats 5] [--sphere-evaluations 20000]
        [--robot-evaluations 4000]

A checkpoint is written every K batches (10 by default on the command line); what
matters is its cost beside K batches of evaluations, which the last column gives for
the robot runs at the paper's batch of 200 robots of 22 simulated seconds
(``ROBOT_BATCH_SECONDS``, about 0.17 s a robot on two workers).
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import tempfile
import time
from pathlib import Path

import qdmod
from benchmarks.environment import environment_line
from qdmod.run.checkpoint_format import read_checkpoint, write_checkpoint
from qdmod.run.state import RunState

#: Seconds of one batch of 200 robots (20 + 2 s simulated each) on two workers.
ROBOT_BATCH_SECONDS = 200 * 0.17


def filled(strategy: str, task: qdmod.Task, evaluations: int, batch: int) -> qdmod.Optimizer:
    """An Optimizer that has run ``evaluations`` of ``strategy`` on ``task``."""
    opt = qdmod.Optimizer(strategy, task, seed=1, lineage=False,
                          strategy_params={"batch_size": batch, "init_size": batch})
    opt.run(evaluations)
    return opt


def measure(opt: qdmod.Optimizer, directory: Path, repeats: int) -> dict[str, float]:
    """Median write and read seconds and file sizes of both formats."""
    data_file, pickle_file = directory / "checkpoint.npz", directory / "checkpoint.pkl"
    times: dict[str, list[float]] = {k: [] for k in ("data_write", "data_read",
                                                      "pickle_write", "pickle_read")}
    for _ in range(repeats):
        started = time.perf_counter()
        write_checkpoint(data_file, opt.state.to_data())
        times["data_write"].append(time.perf_counter() - started)
        started = time.perf_counter()
        with open(pickle_file, "wb") as f:
            pickle.dump(opt.state.to_dict(), f, protocol=5)
        times["pickle_write"].append(time.perf_counter() - started)
        started = time.perf_counter()
        RunState.from_data(read_checkpoint(data_file, fall_back=False))
        times["data_read"].append(time.perf_counter() - started)
        started = time.perf_counter()
        with open(pickle_file, "rb") as f:
            pickle.load(f)
        times["pickle_read"].append(time.perf_counter() - started)
    medians = {k: statistics.median(v) for k, v in times.items()}
    medians["data_bytes"] = data_file.stat().st_size
    medians["pickle_bytes"] = pickle_file.stat().st_size
    return medians


def main(argv: list[str] | None = None) -> int:
    """Prints the table of checkpoint costs."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.checkpoint_cost",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sphere-evaluations", type=int, default=20_000)
    parser.add_argument("--robot-evaluations", type=int, default=4_000)
    args = parser.parse_args(argv)
    surrogate = qdmod.robots.SurrogateLocomotion()
    cases = [
        ("map-elites, sphere 100-D, 100x100", "map-elites",
         qdmod.tasks.Sphere(dim=100, resolution=100), args.sphere_evaluations, 500),
        ("map-elites, robot surrogate", "map-elites", surrogate, args.robot_evaluations, 200),
        ("ga, robot surrogate", "ga", surrogate, args.robot_evaluations, 200),
        ("nsga2, robot surrogate", "nsga2", surrogate, args.robot_evaluations, 200),
    ]
    print(environment_line(f"repeats {args.repeats}, sphere {args.sphere_evaluations} and "
                           f"robot {args.robot_evaluations} evaluations"))
    print("| run | elites/members | data write s | data read s | pickle write s | "
          "pickle read s | data MB | pickle MB | data write+read / robot batch |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, strategy, task, evaluations, batch in cases:
        opt = filled(strategy, task, evaluations, batch)
        members = len(opt.strategy.population())
        with tempfile.TemporaryDirectory() as tmp:
            m = measure(opt, Path(tmp), args.repeats)
        opt.close()
        share = ("" if "sphere" in label else
                 f"{(m['data_write'] + m['data_read']) / ROBOT_BATCH_SECONDS:.2%}")
        print(f"| {label} | {members} | {m['data_write']:.3f} | {m['data_read']:.3f} | "
              f"{m['pickle_write']:.3f} | {m['pickle_read']:.3f} | "
              f"{m['data_bytes'] / 1e6:.2f} | {m['pickle_bytes'] / 1e6:.2f} | {share} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
