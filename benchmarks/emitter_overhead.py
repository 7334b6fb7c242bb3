"""CuriosityEmitter against pyribs' GaussianEmitter, per ask/tell, in a pyribs Scheduler.

Each emitter is built pyribs-style (``sigma``, ``x0``, no qdmod representation) on a
plain ``GridArchive`` and run in a ``ribs.schedulers.Scheduler`` on a sphere for
``--evaluations`` evaluations (the issue's 20 000 by default), in each configuration of
:data:`CONFIGS`. The time inside the emitter's own ``ask`` and ``tell`` is measured (the
archive's ``add``, which is the same for all, is outside it) and so is the whole loop,
both in CPU seconds of the process (``time.process_time``), so that other processes on a
loaded machine count less than in wall time.
Runs alternate between the emitters within a repeat, in an order that alternates
between repeats, and each ratio is the median over repeats of the ratio within a
repeat, so that a change of the machine's load cancels out::

    python -m benchmarks.emitter_overhead [--evaluations 20000] [--repeats 5]

Target (issue 29, item 5): CuriosityEmitter's ask + tell at most 1.5x
GaussianEmitter's, with curiosity selection (tournament of 2) and with uniform
selection (which asks exactly GaussianEmitter's solutions).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from ribs.archives import GridArchive
from ribs.emitters import EmitterBase, GaussianEmitter
from ribs.schedulers import Scheduler

from benchmarks.measurement import Measurement, at_most
from benchmarks.sphere_overhead import load_average
from qdmod.strategies import CuriosityEmitter

#: Target: CuriosityEmitter's ask + tell time at most this many times GaussianEmitter's.
RATIO_TARGET = 1.5
#: (solution dim, batch size, cells per measure): pyribs' default batch of 64 on a small
#: grid, and pyribs' sphere example (batch 540, 100 x 100 cells).
CONFIGS: tuple[tuple[int, int, int], ...] = ((10, 64, 20), (100, 540, 100))
#: The emitters compared, by name.
EMITTERS: dict[str, Callable[..., EmitterBase]] = {
    "gaussian": lambda archive, dim, batch, seed: GaussianEmitter(
        archive, sigma=0.5, x0=np.zeros(dim), batch_size=batch, seed=seed),
    "curiosity": lambda archive, dim, batch, seed: CuriosityEmitter(
        archive, sigma=0.5, x0=np.zeros(dim), batch_size=batch, seed=seed),
    "uniform": lambda archive, dim, batch, seed: CuriosityEmitter(
        archive, sigma=0.5, x0=np.zeros(dim), batch_size=batch, seed=seed,
        selection="uniform"),
}


def _sphere(solutions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Objective (negative sphere, shifted) and the first two coordinates as measures."""
    objective = -np.sum((solutions - 2.048) ** 2, axis=1)
    return objective, np.clip(solutions[:, :2], -5.0, 5.0)


def emitter_run(name: str, dim: int, batch: int, cells: int, evaluations: int,
                seed: int) -> dict[str, Any]:
    """One Scheduler run of one emitter; seconds inside its ask and tell, and in all.

    Parameters
    ----------
    name : str
        A key of :data:`EMITTERS`.
    dim, batch, cells : int
        Solution dimension, batch size, cells per measure of the 2-D grid.
    evaluations : int
        Evaluations in the run (``evaluations // batch`` ask/tell pairs).
    seed : int
        Seed of the archive and the emitter.

    Returns
    -------
    dict
        ``emitter`` (CPU seconds in ask + tell), ``loop`` (CPU seconds of the whole loop),
        ``batches``, ``coverage``.
    """
    archive = GridArchive(solution_dim=dim, dims=(cells, cells), ranges=[(-5, 5)] * 2,
                          seed=seed)
    emitter = EMITTERS[name](archive, dim, batch, seed + 1)
    spent = [0.0]
    ask, tell = emitter.ask, emitter.tell

    def timed_ask() -> np.ndarray:
        start = time.process_time()
        try:
            return ask()
        finally:
            spent[0] += time.process_time() - start

    def timed_tell(*args: Any, **kwargs: Any) -> None:
        start = time.process_time()
        try:
            tell(*args, **kwargs)
        finally:
            spent[0] += time.process_time() - start

    emitter.ask, emitter.tell = timed_ask, timed_tell  # type: ignore[method-assign]
    scheduler = Scheduler(archive, [emitter])
    batches = max(1, evaluations // batch)
    start = time.process_time()
    for _ in range(batches):
        solutions = scheduler.ask()
        scheduler.tell(*_sphere(solutions))
    loop = time.process_time() - start
    return {"emitter": spent[0], "loop": loop, "batches": batches,
            "coverage": float(archive.stats.coverage)}


def emitter_overhead_runs(evaluations: int = 20_000, repeats: int = 5,
                          seed: int = 1) -> pd.DataFrame:
    """Every emitter in every configuration, ``repeats`` times, interleaved.

    A warm-up run of each first (pyribs compiles its numba aggregate on the first add).

    Returns
    -------
    pandas.DataFrame
        One row per run: ``dim``, ``batch``, ``cells``, ``emitter_name``, ``repeat``,
        ``emitter`` and ``loop`` (seconds), ``batches``, ``coverage``, ``load``.
    """
    for name in EMITTERS:
        emitter_run(name, 10, 64, 20, 640, seed)
    rows = []
    names = list(EMITTERS)
    for dim, batch, cells in CONFIGS:
        for r in range(repeats):
            for name in (names if r % 2 == 0 else names[::-1]):
                run = emitter_run(name, dim, batch, cells, evaluations, seed + r)
                rows.append({"dim": dim, "batch": batch, "cells": cells,
                             "emitter_name": name, "repeat": r, **run,
                             "load": load_average()})
    return pd.DataFrame(rows)


def emitter_overhead_summary(runs: pd.DataFrame) -> pd.DataFrame:
    """Per configuration and emitter: median µs per ask/tell, ratios to GaussianEmitter.

    Returns
    -------
    pandas.DataFrame
        Indexed by ``(dim, batch, cells, emitter_name)``: ``us_per_batch`` (emitter's
        ask + tell), ``loop_us_per_batch``, ``ratio`` and ``loop_ratio`` (median over
        repeats of the ratio to GaussianEmitter within a repeat).
    """
    runs = runs.assign(us=runs["emitter"] / runs["batches"] * 1e6,
                       loop_us=runs["loop"] / runs["batches"] * 1e6)
    keys = ["dim", "batch", "cells", "repeat"]
    gauss = runs[runs["emitter_name"] == "gaussian"].set_index(keys)[["us", "loop_us"]]
    joined = runs.merge(gauss.add_suffix("_gaussian"), left_on=keys, right_index=True)
    joined["ratio"] = joined["us"] / joined["us_gaussian"]
    joined["loop_ratio"] = joined["loop_us"] / joined["loop_us_gaussian"]
    out = joined.groupby(["dim", "batch", "cells", "emitter_name"], sort=False)[
        ["us", "loop_us", "ratio", "loop_ratio"]].median()
    return out.rename(columns={"us": "us_per_batch", "loop_us": "loop_us_per_batch"})


def emitter_overhead_measurements(runs: pd.DataFrame) -> list[Measurement]:
    """The performance-table rows of :func:`emitter_overhead_runs`.

    Returns
    -------
    list of Measurement
        Per configuration: µs per ask + tell of each emitter, and the two
        CuriosityEmitter / GaussianEmitter ratios against :data:`RATIO_TARGET`.
    """
    summary = emitter_overhead_summary(runs)
    repeats = runs["repeat"].nunique()
    rows = []
    for (dim, batch, cells, name), row in summary.iterrows():
        conditions = (f"{dim}-D sphere, batch {batch}, {cells}x{cells} grid, "
                      f"median of {repeats}")
        rows.append(Measurement("emitter", f"{name} emitter ask + tell: {conditions}",
                                float(row["us_per_batch"]), "µs/batch"))
        if name != "gaussian":
            rows.append(Measurement(
                "emitter", f"{name} CuriosityEmitter / GaussianEmitter ask + tell: "
                f"{conditions}, ratios within a repeat", float(row["ratio"]), "x",
                at_most(RATIO_TARGET)))
    rows.append(Measurement("emitter", "load average (1 min), highest during the runs",
                            float(runs["load"].max()), ""))
    return rows


def main() -> None:
    """Runs every emitter ``--repeats`` times per configuration and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print(f"load average at the start: {load_average():.2f}")
    runs = emitter_overhead_runs(args.evaluations, args.repeats, args.seed)
    summary = emitter_overhead_summary(runs)
    print(f"{args.evaluations} evaluations per run, {args.repeats} repeats (interleaved), "
          "medians; emitter = time inside the emitter's ask + tell")
    print(f"{'dim':>4} {'batch':>5} {'grid':>7} {'emitter':10} {'us/batch':>9} "
          f"{'ratio':>6} {'loop us':>9} {'ratio':>6}")
    for (dim, batch, cells, name), row in summary.iterrows():
        print(f"{dim:4d} {batch:5d} {f'{cells}x{cells}':>7} {name:10} "
              f"{row['us_per_batch']:9.1f} {row['ratio']:6.2f} "
              f"{row['loop_us_per_batch']:9.1f} {row['loop_ratio']:6.2f}")
    worst = summary.drop(index="gaussian", level="emitter_name")["ratio"].max()
    print(f"worst CuriosityEmitter / GaussianEmitter ask + tell: {worst:.2f} "
          f"(target <= {RATIO_TARGET:g})")
    print(f"load average during the runs: {runs['load'].min():.2f}-{runs['load'].max():.2f}")


if __name__ == "__main__":
    main()
