"""Stepping-stone metrics of a whole final population out of 100 000 recorded individuals.

A real run: MAP-Elites (qdmod's defaults: 1000 initial genomes, batches of 200, uniform
selection with some crossover) on the planar arm, ``--dof`` joints, a ``--resolution``
squared grid, ``--evaluations`` evaluations, lineage recorded in SQLite (no genomes,
the default for real vectors). The same run is repeated without lineage to time the
recording. Then, from the stored file, as ``qdmod analyse`` does:

* opening the store and loading every individual into a :class:`Genealogy`;
* :func:`qdmod.analysis.population_ancestry` for every member of the final archive
  (number of ancestors, age, ancestry coverage and ancestry QD-score);
* :func:`qdmod.analysis.ancestry_over_time` at ten evaluation counts.

Usage::

    python benchmarks/bench_ancestry.py [--evaluations 100000] [--dof 8]
        [--resolution 50] [--seed 1] [--repeats 3] [--strategy map-elites]

Target: ``population_ancestry`` of the final population in under 10 s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import qdmod
from qdmod.analysis import Genealogy, ancestry_over_time, population_ancestry
from qdmod.lineage import LineageStore


def timed_run(strategy: str, task: qdmod.Task, evaluations: int, seed: int,
              lineage: Path | bool) -> tuple[float, qdmod.Result]:
    """Runs the strategy with its default parameters; returns (seconds, result)."""
    start = time.perf_counter()
    opt = qdmod.Optimizer(strategy, task, seed=seed, lineage=lineage)
    result = opt.run(evaluations)
    opt.close()
    return time.perf_counter() - start, result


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
    task = qdmod.tasks.Arm(dof=args.dof, resolution=args.resolution)
    space = task.descriptor_space
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lineage.sqlite"
        plain, recorded = [], []
        for r in range(args.repeats):  # alternating, the analysed store is the last one
            path.unlink(missing_ok=True)
            run = (args.strategy, task, args.evaluations, args.seed + r)
            plain.append(timed_run(*run, lineage=False)[0])
            seconds, result = timed_run(*run, lineage=path)
            recorded.append(seconds)
        print(f"{args.strategy} on {task!r}, {args.evaluations} evaluations, "
              f"median of {args.repeats} alternating repeats")
        print(f"run without lineage {np.median(plain):8.2f} s")
        print(f"run with lineage    {np.median(recorded):8.2f} s  "
              f"(recording {100 * (np.median(recorded) / np.median(plain) - 1):+.1f}%, "
              f"file {path.stat().st_size / 2**20:.1f} MiB)")

        start = time.perf_counter()
        store = LineageStore(path, readonly=True)
        genealogy = Genealogy.from_store(store, space)
        load = time.perf_counter() - start
        start = time.perf_counter()
        metrics = population_ancestry(store, space, genealogy=genealogy)
        per_population = time.perf_counter() - start
        start = time.perf_counter()
        cold = population_ancestry(LineageStore(path, readonly=True), space)
        cold_total = time.perf_counter() - start
        ks = np.linspace(store.evaluations / 10, store.evaluations, 10).astype(int).tolist()
        start = time.perf_counter()
        over_time = ancestry_over_time(store, space, ks)
        over_time_s = time.perf_counter() - start

        print(f"recorded individuals {len(store)}; final population {len(metrics)} "
              f"(archive of {result.archive.stats.num_elites})")
        print(f"load store + Genealogy          {load:8.2f} s")
        print(f"population_ancestry (loaded)    {per_population:8.2f} s")
        print(f"population_ancestry (from file) {cold_total:8.2f} s  (target < 10 s)")
        print(f"ancestry_over_time, 10 counts   {over_time_s:8.2f} s")
        assert metrics.equals(cold)
        print("final population means: "
              f"ancestors {metrics['num_ancestors'].mean():.1f} "
              f"(max {metrics['num_ancestors'].max()}), "
              f"age {metrics['age'].mean():.0f}, "
              f"ancestry coverage {metrics['ancestry_coverage'].mean():.4f}, "
              f"ancestry QD-score {metrics['ancestry_qd_score'].mean():.1f}")
        print(f"ancestors at the ten counts: "
              f"{', '.join(f'{v:.1f}' for v in over_time['num_ancestors'])}")
        store.close()


if __name__ == "__main__":
    main()
