"""Stepping-stone metrics of a whole final population out of many recorded individuals.

A real run: a strategy with its default parameters (MAP-Elites: 1000 initial genomes,
batches of 200, uniform selection with some crossover) on the planar arm, lineage
recorded in SQLite (no genomes, the default for real vectors); the same run is
repeated without lineage to time the recording (after a short warm-up run, so that
the first run does not pay for imports and caches). Then, from the stored file, as
``qdmod analyse`` does: opening the store and loading every individual into a
:class:`~qdmod.analysis.Genealogy`; :func:`~qdmod.analysis.population_ancestry` for
every member of the final population; :func:`~qdmod.analysis.ancestry_over_time` at
ten evaluation counts.

Usage::

    python -m benchmarks.ancestry [--evaluations 100000] [--dof 8] [--resolution 50]
        [--seed 1] [--repeats 3] [--strategy map-elites]

Target: ``population_ancestry`` of the final population in under 10 s.
``qdmod bench perf --only ancestry`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import qdmod
from benchmarks.measurement import Measurement, at_most
from qdmod.analysis import Genealogy, ancestry_over_time, population_ancestry
from qdmod.lineage import LineageStore

#: Target: population_ancestry of the final population, from the file, in under this (s).
POPULATION_ANCESTRY_TARGET_S = 10.0


def timed_run(strategy: str, task: qdmod.Task, evaluations: int, seed: int,
              lineage: Path | bool) -> tuple[float, qdmod.Result]:
    """Runs the strategy with its default parameters.

    Parameters
    ----------
    strategy : str
        A registered strategy.
    task : qdmod.Task
    evaluations : int
        The run's budget.
    seed : int
    lineage : Path or bool
        Where to record the lineage, or False for none.

    Returns
    -------
    tuple
        ``(seconds, result)``.
    """
    start = time.perf_counter()
    opt = qdmod.Optimizer(strategy, task, seed=seed, lineage=lineage)
    result = opt.run(evaluations)
    opt.close()
    return time.perf_counter() - start, result


def _timed(function: Any, *args: Any, **kwargs: Any) -> tuple[float, Any]:
    """``(seconds, function(*args, **kwargs))``."""
    start = time.perf_counter()
    value = function(*args, **kwargs)
    return time.perf_counter() - start, value


def _from_file(path: Path, space: qdmod.DescriptorSpace) -> Any:
    """:func:`population_ancestry` of the store at ``path``, opened and closed here."""
    store = LineageStore(path, readonly=True)
    try:
        return population_ancestry(store, space)
    finally:
        store.close()


def ancestry_figures(evaluations: int = 100_000, dof: int = 8, resolution: int = 50,
                     seed: int = 1, repeats: int = 3,
                     strategy: str = "map-elites") -> dict[str, Any]:
    """Makes the runs, then times the ancestry metrics on the last run's stored lineage.

    Parameters
    ----------
    evaluations : int
        Budget of every run.
    dof, resolution : int
        Joints of the arm, and cells per side of its descriptor grid.
    seed : int
        Seed of the first pair of runs (pair ``r`` uses ``seed + r``).
    repeats : int
        Pairs of runs without and with lineage, alternating.
    strategy : str
        Any registered strategy (population-based ones have far larger ancestries
        through crossover).

    Returns
    -------
    dict
        One row: the conditions (``strategy``, ``task`` (its repr), ``evaluations``,
        ``repeats``); ``run_s_plain``, ``run_s_lineage`` (medians), ``file_bytes``;
        ``individuals``, ``population``, ``archive_elites``; the seconds of
        ``load_s`` (store + Genealogy), ``population_ancestry_s`` (loaded),
        ``population_ancestry_file_s`` (from the file, loading included),
        ``over_time_s`` (ten counts); the final population's means ``ancestors``,
        ``max_ancestors``, ``age``, ``ancestry_coverage`` (of the reachable cells),
        ``ancestry_qd_score``; and
        ``ancestors_over_time`` (list of the mean number of ancestors at the ten counts).

    Raises
    ------
    AssertionError
        When the metrics from the loaded genealogy and from the file differ.
    """
    task = qdmod.tasks.Arm(dof=dof, resolution=resolution)
    space = task.descriptor_space
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lineage.sqlite"
        timed_run(strategy, task, min(evaluations, 2000), seed, lineage=path)  # warm-up
        plain, recorded = [], []
        for r in range(repeats):  # alternating, the analysed store is the last one
            path.unlink(missing_ok=True)
            run = (strategy, task, evaluations, seed + r)
            plain.append(timed_run(*run, lineage=False)[0])
            seconds, result = timed_run(*run, lineage=path)
            recorded.append(seconds)
        start = time.perf_counter()
        store = LineageStore(path, readonly=True)
        genealogy = Genealogy.from_store(store, space)
        load = time.perf_counter() - start
        per_population, metrics = _timed(population_ancestry, store, space,
                                         genealogy=genealogy)
        cold_s, cold = _timed(_from_file, path, space)
        ks = np.linspace(store.evaluations / 10, store.evaluations, 10).astype(int).tolist()
        over_time_s, over_time = _timed(ancestry_over_time, store, space, ks)
        assert metrics.equals(cold)
        figures = {
            "strategy": strategy, "task": repr(task), "evaluations": evaluations,
            "repeats": repeats,
            "run_s_plain": float(np.median(plain)), "run_s_lineage": float(np.median(recorded)),
            "file_bytes": path.stat().st_size,
            "individuals": len(store), "population": len(metrics),
            "archive_elites": int(result.archive.stats.num_elites),
            "load_s": load, "population_ancestry_s": per_population,
            "population_ancestry_file_s": cold_s, "over_time_s": over_time_s,
            "ancestors": float(metrics["num_ancestors"].mean()),
            "max_ancestors": int(metrics["num_ancestors"].max()),
            "age": float(metrics["age"].mean()),
            "ancestry_coverage": float(metrics["ancestry_coverage_reachable"].mean()),
            "ancestry_qd_score": float(metrics["ancestry_qd_score"].mean()),
            "ancestors_over_time": over_time["num_ancestors"].tolist(),
        }
        store.close()
    return figures


def ancestry_measurements(figures: dict[str, Any]) -> list[Measurement]:
    """The performance-table rows of :func:`ancestry_figures`.

    Parameters
    ----------
    figures : dict
        As returned by :func:`ancestry_figures`.

    Returns
    -------
    list of Measurement
        Run times without and with lineage, the recording's cost and file size, and
        the times of loading the store and of the ancestry metrics.
    """
    f = figures
    run = (f"{f['strategy']} on {f['task']}, {f['evaluations']} evaluations, "
           f"median of {f['repeats']}")
    stored = f"{f['individuals']} recorded individuals"
    members = f"{f['population']} members of the final population, {stored}"
    return [
        Measurement("ancestry", f"run without lineage: {run}", f["run_s_plain"], "s"),
        Measurement("ancestry", f"run with lineage: {run}", f["run_s_lineage"], "s"),
        Measurement("ancestry", f"lineage recording, added to the run (noisy): {run}",
                    100 * (f["run_s_lineage"] / f["run_s_plain"] - 1), "%"),
        Measurement("ancestry", f"lineage file size: {stored}", f["file_bytes"] / 2**20,
                    "MiB"),
        Measurement("ancestry", f"load store + Genealogy: {stored}", f["load_s"], "s"),
        Measurement("ancestry", f"population_ancestry, genealogy loaded: {members}",
                    f["population_ancestry_s"], "s"),
        Measurement("ancestry", f"population_ancestry from the file: {members}",
                    f["population_ancestry_file_s"], "s",
                    at_most(POPULATION_ANCESTRY_TARGET_S)),
        Measurement("ancestry", f"ancestry_over_time at 10 evaluation counts: {stored}",
                    f["over_time_s"], "s"),
    ]

def main() -> None:
    """Makes the run, then times the ancestry metrics on its stored lineage."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=100_000)
    parser.add_argument("--dof", type=int, default=8)
    parser.add_argument("--resolution", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--strategy", default="map-elites",
                        help="any registered strategy (population-based ones have far "
                             "larger ancestries through crossover)")
    args = parser.parse_args()
    f = ancestry_figures(args.evaluations, args.dof, args.resolution, args.seed,
                         args.repeats, args.strategy)
    print(f"{f['strategy']} on {f['task']}, {f['evaluations']} evaluations, "
          f"median of {f['repeats']} alternating repeats")
    print(f"run without lineage {f['run_s_plain']:8.2f} s")
    print(f"run with lineage    {f['run_s_lineage']:8.2f} s  "
          f"(recording {100 * (f['run_s_lineage'] / f['run_s_plain'] - 1):+.1f}%, "
          f"file {f['file_bytes'] / 2**20:.1f} MiB)")
    print(f"recorded individuals {f['individuals']}; final population {f['population']} "
          f"(archive of {f['archive_elites']})")
    print(f"load store + Genealogy          {f['load_s']:8.2f} s")
    print(f"population_ancestry (loaded)    {f['population_ancestry_s']:8.2f} s")
    print(f"population_ancestry (from file) {f['population_ancestry_file_s']:8.2f} s  "
          f"(target < {POPULATION_ANCESTRY_TARGET_S:g} s)")
    print(f"ancestry_over_time, 10 counts   {f['over_time_s']:8.2f} s")
    print("final population means: "
          f"ancestors {f['ancestors']:.1f} (max {f['max_ancestors']}), "
          f"age {f['age']:.0f}, "
          f"ancestry coverage of reachable cells {f['ancestry_coverage']:.4f}, "
          f"ancestry QD-score {f['ancestry_qd_score']:.1f}")
    print(f"ancestors at the ten counts: "
          f"{', '.join(f'{v:.1f}' for v in f['ancestors_over_time'])}")


if __name__ == "__main__":
    main()
