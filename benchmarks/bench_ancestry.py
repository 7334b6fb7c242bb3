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

The measuring code is ``qdmod.bench.perf.ancestry``; ``qdmod bench perf --only
ancestry`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse

from qdmod.bench.perf.ancestry import POPULATION_ANCESTRY_TARGET_S, ancestry_figures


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
