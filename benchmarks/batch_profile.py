"""Where a MAP-Elites batch's time goes: qdmod's loop part by part, beside the raw pyribs loop.

The 100-D sphere of :mod:`benchmarks.sphere_overhead` (batch 540, 100 x 100 grid, sigma
0.5). Timers wrap the methods each part runs (:data:`QDMOD_PARTS`, :data:`RAW_PARTS`)
for ``--batches`` batches after a warm-up, in runs that alternate between the two loops;
every figure is the median over ``--repeats`` runs, in microseconds per batch::

    python -m benchmarks.batch_profile --batches 3000 --repeats 3

A wrapped method costs a few hundred nanoseconds more per call, the same in both loops.
Parts are nested: an indented part is inside the one above it.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pandas as pd
from ribs.archives import GridArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler

import benchmarks.sphere_overhead as sphere_overhead
import qdmod
import qdmod.evaluation.safe
from benchmarks.sphere_overhead import BATCH, BOUND, DIM, load_average
from qdmod.evaluation.evaluator import Evaluator
from qdmod.optimizer import Optimizer
from qdmod.representations.gaussian_vector import GaussianVector
from qdmod.strategies.curiosity_emitter import CuriosityEmitter
from qdmod.strategies.map_elites import MapElites

#: qdmod's parts: (label, owner, attribute); two spaces of indent per level of nesting.
QDMOD_PARTS: tuple[tuple[str, Any, str], ...] = (
    ("batch (Optimizer.step)", Optimizer, "step"),
    ("  ask", Optimizer, "ask"),
    ("    draw parents", CuriosityEmitter, "_select"),
    ("    mutate", GaussianVector, "mutate"),
    ("  evaluate", Evaluator, "evaluate"),
    ("    the sphere itself", qdmod.tasks.Sphere, "evaluate"),
    ("    validation", qdmod.evaluation.safe, "validate_evaluations"),
    ("  tell", Optimizer, "_tell"),
    ("    strategy.tell", MapElites, "tell"),
    ("      archive.add", GridArchive, "add"),
    ("      every cell's elite id", CuriosityEmitter, "elite_ids"),
    ("      curiosity credit", CuriosityEmitter, "tell_inserted"),
    ("    metrics row", Optimizer, "_record"),
)
#: The raw loop's parts, as :data:`QDMOD_PARTS`; the whole batch is timed around them.
RAW_PARTS: tuple[tuple[str, Any, str], ...] = (
    ("  ask (scheduler.ask)", Scheduler, "ask"),
    ("    draw parents (sample_elites)", GridArchive, "sample_elites"),
    ("  evaluate (the sphere)", sphere_overhead, "sphere"),
    ("  tell (scheduler.tell)", Scheduler, "tell"),
    ("      archive.add", GridArchive, "add"),
)


@contextlib.contextmanager
def timers(parts: tuple[tuple[str, Any, str], ...]) -> Iterator[dict[str, float]]:
    """Wraps each part's method with a timer; yields the seconds spent in each label.

    The methods are restored on leaving, whatever happens.
    """
    seconds: dict[str, float] = defaultdict(float)
    saved = [(owner, name, getattr(owner, name)) for _, owner, name in parts]
    try:
        for (label, owner, name), (_, _, method) in zip(parts, saved, strict=True):
            setattr(owner, name, _timed(label, method, seconds))
        yield seconds
    finally:
        for owner, name, method in saved:
            setattr(owner, name, method)


def _timed(label: str, method: Callable[..., Any],
           seconds: dict[str, float]) -> Callable[..., Any]:
    def timed(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            seconds[label] += time.perf_counter() - start
    return timed


def qdmod_profile(batches: int, seed: int = 1, warmup: int = 3) -> dict[str, float]:
    """µs per batch in each of :data:`QDMOD_PARTS`, over ``batches`` batches."""
    strategy = MapElites(selection="uniform", init_size=BATCH, batch_size=BATCH,
                         p_crossover=0.0)
    with tempfile.TemporaryDirectory() as tmp:
        opt = qdmod.Optimizer(strategy=strategy, task=qdmod.tasks.Sphere(dim=DIM), seed=seed,
                              run_dir=tmp, lineage=False)
        for _ in range(warmup):
            opt.step()
        with timers(QDMOD_PARTS) as seconds:
            for _ in range(batches):
                opt.step()
        opt.close()
    return {label: seconds[label] / batches * 1e6 for label, _, _ in QDMOD_PARTS}


def raw_profile(batches: int, seed: int = 1, warmup: int = 3) -> dict[str, float]:
    """µs per batch of the raw pyribs loop and of each of :data:`RAW_PARTS`."""
    max_bound = DIM / 2 * BOUND
    archive = GridArchive(solution_dim=DIM, dims=(100, 100),
                          ranges=[(-max_bound, max_bound)] * 2, seed=seed)
    emitters = [GaussianEmitter(archive, x0=np.zeros(DIM), sigma=0.5, batch_size=BATCH,
                                seed=s) for s in np.random.SeedSequence(seed).spawn(1)]
    scheduler = Scheduler(archive, emitters, None)

    def step() -> None:
        solutions = scheduler.ask()
        objectives, measures = sphere_overhead.sphere(solutions)
        scheduler.tell(objectives, measures)
        _ = archive.stats.qd_score, archive.stats.coverage

    for _ in range(warmup):  # the first add compiles pyribs' numba aggregate
        step()
    with timers(RAW_PARTS) as seconds:
        start = time.perf_counter()
        for _ in range(batches):
            step()
        whole = time.perf_counter() - start
    return {"batch (the loop)": whole / batches * 1e6,
            **{label: seconds[label] / batches * 1e6 for label, _, _ in RAW_PARTS}}


def batch_profile(batches: int = 3000, repeats: int = 3) -> tuple[pd.Series, pd.Series]:
    """The medians of :func:`qdmod_profile` and :func:`raw_profile`, runs alternating.

    Returns
    -------
    tuple of pandas.Series
        qdmod's and the raw loop's µs per batch, indexed by part label.
    """
    ours, raw = [], []
    for r in range(repeats):
        pair = (qdmod_profile, raw_profile) if r % 2 == 0 else (raw_profile, qdmod_profile)
        for profile in pair:
            (ours if profile is qdmod_profile else raw).append(profile(batches))
    return pd.DataFrame(ours).median(), pd.DataFrame(raw).median()


def main() -> None:
    """Prints both profiles and the ratio of their whole batches."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"load average at the start: {load_average():.2f}")
    ours, raw = batch_profile(args.batches, args.repeats)
    print(f"100-D sphere, {args.batches} batches x {BATCH}, median of {args.repeats} runs, "
          "microseconds per batch")
    print("qdmod MAP-Elites (no lineage)")
    for label, value in ours.items():
        print(f"  {label:34} {value:8.1f}")
    print("raw pyribs loop")
    for label, value in raw.items():
        print(f"  {label:34} {value:8.1f}")
    ratio = ours["batch (Optimizer.step)"] / raw["batch (the loop)"]
    print(f"whole batch, qdmod / raw pyribs: {ratio:.3f}")
    print(f"load average at the end: {load_average():.2f}")


if __name__ == "__main__":
    main()
