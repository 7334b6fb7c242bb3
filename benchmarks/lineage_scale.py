"""The lineage store at the paper's scale: a synthetic store of robot individuals.

Writes a store of ``--individuals`` robot individuals (default 1 million, a paper-budget
run is 100 000 and the paper's experiments about 9 million) through the store's own
API (:meth:`~qdmod.lineage.LineageStore.write_batch`, batches of 200 as in the paper),
with real robot genomes: a pool of morphologies evolved by the robot representation's
own mutation, each individual storing one of them, so that every row's genome is
compressed on its own as in a run. Parents and membership follow a MAP-Elites run on a
grid of ``--cells`` cells: each child has a parent drawn from the current archive (and a
second one, by crossover, with probability 0.1), and one child in ten replaces its
cell's elite.

Then times, each query in a fresh process (so that its peak resident memory, printed
too, is the query's own plus the interpreter's): ``ancestry(id)`` of late individuals,
``population_at(k)``, and :func:`qdmod.analysis.ancestry.population_ancestry` of the
final archive. Prints the file size, bytes per individual, the time spent writing and
its share of a robot run (against ``--robot-seconds``, the evaluation time of one robot,
by default that of ``qdmod bench perf --only robot`` for 10 modules and 5 servos, 20 + 2
s simulated), and extrapolates size and write time linearly to 9 million evaluations.

Usage::

    python -m benchmarks.lineage_scale [--individuals 1000000] [--cells 1000]

``qdmod bench perf --only store`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.measurement import Measurement, at_most

BATCH = 200
#: Seconds one robot evaluation of 10 modules and 5 servos takes (20 + 2 s simulated,
#: one core; ``benchmarks/results/perf-quick.md``).
ROBOT_SECONDS = 0.751
#: The paper's experiments, in evaluations, for the extrapolation.
PAPER_EVALUATIONS = 9_000_000
#: Targets: ms per ancestry query, s per population_ancestry, s per population_at,
#: MB of file, MB of peak memory per query, % of a robot run spent writing.
TARGETS = {"ancestry_ms": 50.0, "population_ancestry_s": 10.0, "population_at_s": 1.0,
           "file_mb": 600.0, "peak_mb": 1024.0, "write_percent": 2.0}


def genome_pool(size: int, seed: int) -> list[str]:
    """``size`` robot genomes' JSON, evolved by the representation's mutation."""
    from qdmod.robots.operators import MorphologyRepresentation

    representation = MorphologyRepresentation()
    rng = np.random.default_rng(seed)
    genomes = [representation.random_one(rng) for _ in range(size)]
    for _ in range(20):
        genomes = [representation.mutate_one(g, rng) for g in genomes]
    return [representation.serialize(g) for g in genomes]


def write_store(path: Path, individuals: int, cells: int, seed: int,
                pool: int = 2000) -> dict[str, float]:
    """Writes the synthetic store (genomes drawn from ``pool`` evolved ones); its figures.

    Returns
    -------
    dict
        ``write_s`` (wall time from the first write_batch to the end of close),
        ``call_s`` (time inside write_batch calls, the optimiser's own share),
        ``individuals``, ``batches``.
    """
    import qdmod
    from qdmod.lineage import LineageStore

    rng = np.random.default_rng(seed)
    genomes = genome_pool(pool, seed)
    store = LineageStore(path, ["descriptor_0", "descriptor_1"])
    store.set_meta(strategy="map-elites", membership="archive", config={"synthetic": True})
    archive = np.full(cells, -1, dtype=np.int64)
    next_id, batch_index, call = 0, 0, 0.0
    start = time.perf_counter()
    while next_id < individuals:
        n = min(BATCH, individuals - next_id)
        ids = np.arange(next_id, next_id + n, dtype=np.int64)
        parents = np.full((n, 2), -1, dtype=np.int64)
        members = archive[archive >= 0]
        if len(members):
            parents[:, 0] = rng.choice(members, n)
            crossed = rng.random(n) < 0.1
            parents[crossed, 1] = rng.choice(members, int(crossed.sum()))
        cell = rng.integers(0, cells, n)
        wins = (rng.random(n) < 0.1) | (archive[cell] < 0)
        won: dict[int, int] = {}  # cell -> this batch's child that holds it now
        for i in np.flatnonzero(wins).tolist():
            won[int(cell[i])] = int(ids[i])
        taken = np.fromiter(won, dtype=np.int64, count=len(won))
        left = archive[taken][archive[taken] >= 0]
        archive[taken] = np.fromiter(won.values(), dtype=np.int64, count=len(won))
        entered = np.sort(np.fromiter(won.values(), dtype=np.int64, count=len(won)))
        batch = qdmod.Individuals(
            genomes=np.zeros((n, 0)), parents=parents,
            operators=np.where(parents[:, 1] >= 0, "crossover", "mutation").astype(object),
            ids=ids, births=np.full(n, next_id), fitness=rng.random(n),
            descriptors=(cell[:, None] + rng.random((n, 2))) / cells,
            status=np.full(n, "ok", dtype=object), errors=np.full(n, None, dtype=object))
        texts = [genomes[j] for j in rng.integers(0, len(genomes), n).tolist()]
        before = time.perf_counter()
        store.write_batch(batch, batch_index, next_id + n, entered=entered, left=left,
                          genomes=texts)
        call += time.perf_counter() - before
        next_id += n
        batch_index += 1
    store.close()
    return {"write_s": time.perf_counter() - start, "call_s": call,
            "individuals": float(next_id), "batches": float(batch_index)}


_QUERY = textwrap.dedent("""
    import json, resource, sys, time
    import numpy as np
    from qdmod.lineage import LineageStore
    path, what, cells = sys.argv[1], sys.argv[2], int(sys.argv[3])
    store = LineageStore(path, readonly=True)
    n = len(store)
    times, sizes = [], []
    if what == "ancestry":
        for ident in np.linspace(n // 2, n - 1, 20).astype(int).tolist():
            start = time.perf_counter()
            sizes.append(len(store.ancestry(ident)) - 1)
            times.append(time.perf_counter() - start)
    elif what == "population_at":
        for k in np.linspace(n // 10, n, 5).astype(int).tolist():
            start = time.perf_counter()
            sizes.append(len(store.population_at(k)))
            times.append(time.perf_counter() - start)
    else:
        from qdmod.analysis.ancestry import population_ancestry
        from qdmod.descriptor_space import DescriptorSpace
        space = DescriptorSpace(names=("descriptor_0", "descriptor_1"), lower=(0.0, 0.0),
                                upper=(1.0, 1.0), resolution=(cells, 1))
        start = time.perf_counter()
        frame = population_ancestry(store, space)
        times.append(time.perf_counter() - start)
        sizes.append(len(frame))
        sizes.append(float(frame["num_ancestors"].mean()))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"times": times, "sizes": sizes, "peak_mb": peak}))
""")


def time_query(path: Path, what: str, cells: int) -> dict[str, Any]:
    """Runs one query kind on the store in a fresh process; its times, sizes and peak."""
    done = subprocess.run([sys.executable, "-c", _QUERY, str(path), what, str(cells)],
                          capture_output=True, text=True, check=True,
                          cwd=Path(__file__).resolve().parent.parent)
    return json.loads(done.stdout.strip().splitlines()[-1])


def lineage_scale_figures(individuals: int, cells: int, seed: int,
                          robot_seconds: float = ROBOT_SECONDS,
                          pool: int = 2000) -> dict[str, Any]:
    """Writes the store, runs the queries and returns every figure."""
    with tempfile.TemporaryDirectory(prefix="qdmod-store-bench-") as tmp:
        path = Path(tmp) / "lineage.sqlite"
        figures: dict[str, Any] = write_store(path, individuals, cells, seed, pool)
        figures["file_bytes"] = float(path.stat().st_size)
        figures["leftovers"] = sorted(p.name for p in Path(tmp).iterdir() if p != path)
        for what in ("ancestry", "population_at", "population_ancestry"):
            figures[what] = time_query(path, what, cells)
    figures["robot_seconds"] = robot_seconds
    figures["write_percent"] = 100 * figures["write_s"] / (individuals * robot_seconds)
    return figures


def lineage_scale_measurements(f: dict[str, Any]) -> list[Measurement]:
    """The figures as rows of ``qdmod bench perf``'s table."""
    n = int(f["individuals"])
    store = f"synthetic store, {n:,} robot individuals with genomes"
    ancestry, at, pa = f["ancestry"], f["population_at"], f["population_ancestry"]
    scale = PAPER_EVALUATIONS / n
    return [
        Measurement("store", f"file size: {store}", f["file_bytes"] / 1e6, "MB",
                    at_most(TARGETS["file_mb"] * n / 1e6)),
        Measurement("store", f"bytes per individual: {store}", f["file_bytes"] / n, "B"),
        Measurement("store", f"writing, % of a robot run ({f['robot_seconds']:g} s per "
                             f"robot): {store}", f["write_percent"], "%",
                    at_most(TARGETS["write_percent"])),
        Measurement("store", f"time inside write_batch (optimiser's thread): {store}",
                    1e3 * f["call_s"] / f["batches"], "ms/batch"),
        Measurement("store", f"ancestry(id), median of 20 late individuals (median "
                             f"{np.median(ancestry['sizes']):.0f} ancestors): {store}",
                    1e3 * float(np.median(ancestry["times"])), "ms",
                    at_most(TARGETS["ancestry_ms"])),
        Measurement("store", f"population_at(k), worst of 5 k: {store}",
                    max(at["times"]), "s", at_most(TARGETS["population_at_s"])),
        Measurement("store", f"population_ancestry of the final archive ({pa['sizes'][0]} "
                             f"members, mean {pa['sizes'][1]:.0f} ancestors): {store}",
                    pa["times"][0], "s", at_most(TARGETS["population_ancestry_s"])),
        Measurement("store", f"peak memory of a query process (worst of the three): {store}",
                    max(ancestry["peak_mb"], at["peak_mb"], pa["peak_mb"]), "MB",
                    at_most(TARGETS["peak_mb"])),
        Measurement("store", f"extrapolated to {PAPER_EVALUATIONS:,} evaluations: file size",
                    f["file_bytes"] * scale / 1e9, "GB"),
        Measurement("store", f"extrapolated to {PAPER_EVALUATIONS:,} evaluations: writing",
                    f["write_s"] * scale / 60, "min"),
    ]


def main() -> None:
    """Runs the benchmark and prints its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--individuals", type=int, default=1_000_000)
    parser.add_argument("--cells", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--robot-seconds", type=float, default=ROBOT_SECONDS)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} before", flush=True)
    f = lineage_scale_figures(args.individuals, args.cells, args.seed, args.robot_seconds)
    for m in lineage_scale_measurements(f):
        target = "" if m.target is None else (f"  target {m.target.text()}  "
                                              f"{'met' if m.target.met(m.value) else 'MISSED'}")
        print(f"{m.measurement}: {m.value:.4g} {m.unit}{target}")
    print(f"files left beside the store after closing it: {f['leftovers'] or 'none'}")
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
