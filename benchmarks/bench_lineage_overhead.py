"""Cost of lineage recording on a robot run: the same seeded run with and without it.

Usage::

    python benchmarks/bench_lineage_overhead.py [--evaluations 200] [--repeats 3]

Both runs evaluate exactly the same robots (same seed); the lineage run also writes
every individual, its genome (JSON) and its membership events to SQLite. Prints the
wall times, the median overhead and the store's size, and, because a shared machine
makes whole-run timings noisy, the time spent inside the lineage recorder as a share of
the same run's wall time (measured in one run). Target: at most 3%.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import qdmod

RECORDING_SECONDS: list[float] = []


def _timed(on_batch):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        on_batch(*args, **kwargs)
        RECORDING_SECONDS.append(time.perf_counter() - start)

    return wrapper


def run(evaluations: int, lineage: bool, sim_seconds: float) -> tuple[float, int, float]:
    """Seconds of one MAP-Elites robot run, the lineage file's size in bytes, and the
    seconds spent recording lineage."""
    RECORDING_SECONDS.clear()
    with tempfile.TemporaryDirectory() as tmp:
        task = qdmod.robots.Locomotion.paper("map-elites", sim_seconds=sim_seconds)
        start = time.perf_counter()
        with qdmod.Optimizer("map-elites", task, seed=1, run_dir=tmp, lineage=lineage,
                             strategy_params={"init_size": 50, "batch_size": 50}) as opt:
            if opt.lineage is not None:
                opt.lineage.on_batch = _timed(opt.lineage.on_batch)
            opt.run(evaluations)
        seconds = time.perf_counter() - start
        store = Path(tmp) / "lineage.sqlite"
        size = store.stat().st_size if store.exists() else 0
    return seconds, size, sum(RECORDING_SECONDS)


def main() -> None:
    """Alternates runs with and without lineage and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    args = parser.parse_args()
    run(50, True, 1.0)  # warm up imports and shape caches
    without, with_, sizes, shares = [], [], [], []
    for _ in range(args.repeats):
        without.append(run(args.evaluations, False, args.sim_seconds)[0])
        seconds, size, recording = run(args.evaluations, True, args.sim_seconds)
        with_.append(seconds)
        sizes.append(size)
        shares.append(recording / seconds)
    print(f"MAP-Elites on locomotion (flat), {args.evaluations} evaluations of "
          f"{args.sim_seconds} s + 2 s, {args.repeats} repeats (alternating), 1 process")
    print(f"without lineage: {', '.join(f'{s:.2f}' for s in without)} s")
    print(f"with lineage:    {', '.join(f'{s:.2f}' for s in with_)} s")
    overhead = np.median(with_) / np.median(without) - 1
    print(f"whole-run difference: {100 * overhead:+.2f}% (noisy on a shared machine)")
    print(f"time inside the lineage recorder: {100 * np.median(shares):.3f}% of the run's "
          f"wall time (target <= 3%); store {sizes[-1] / 1024:.0f} KiB for "
          f"{args.evaluations} robots")


if __name__ == "__main__":
    main()
