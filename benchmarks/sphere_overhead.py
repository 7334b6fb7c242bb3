"""Optimizer overhead: qdmod's MAP-Elites against a raw pyribs loop on the 100-D sphere.

Both run pyribs' sphere-example MAP-Elites configuration (GridArchive 100 x 100,
GaussianEmitter sigma 0.5, x0 = 0, 540 solutions per iteration, no crossover) for the
same number of iterations, in one process. The raw loop is written as pyribs' own
``examples/sphere.py`` writes it for ``map_elites`` (archive seeded with the seed, the
emitter with a child of ``SeedSequence(seed)``, ``Scheduler(archive, emitters, None)``,
QD-score and coverage read after every iteration), on the same sphere function as
qdmod's task (the example's also computes gradients, which MAP-Elites does not use).
qdmod additionally keeps an id, parents, birth and operator for every individual and
records metrics after every batch; it runs once without and once with its SQLite
lineage store.

The loops are interleaved: every repeat runs all three, in an order that alternates
between repeats, and each ratio is the median over repeats of the ratio within one
repeat, so that a change of the machine's load between repeats cancels out.

Usage::

    python -m benchmarks.sphere_overhead [--iterations 1000] [--repeats 3] [--seed 1]

Prints the wall times, the ratios to pyribs, the cost of lineage recording, QD-scores
and coverages and the load average. Targets: qdmod without lineage at most 1.1x the
raw loop's time, with lineage at most 1.25x; QD-score and coverage within 1 % of
pyribs'. ``qdmod bench perf --only sphere`` measures the same in the suite's table.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
import pandas as pd
from ribs.archives import GridArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler

import qdmod
from benchmarks.measurement import Measurement, at_most, near
from qdmod.tasks.sphere import BOUND, sphere

DIM = 100
BATCH = 540
#: Target: qdmod's time without lineage at most this many times the raw loop's.
RATIO_TARGET = 1.1
#: Target: qdmod's time with lineage (the default) at most this many times the raw loop's.
LINEAGE_RATIO_TARGET = 1.25
#: Target: lineage recording at most this fraction on top of qdmod's time (its own share,
#: issue 16).
LINEAGE_TARGET = 0.15
#: Target: qdmod's QD-score and coverage within this relative tolerance of pyribs'.
SCORE_TOLERANCE = 0.01
#: The three loops of :func:`sphere_overhead_runs`.
LOOPS = ("pyribs", "qdmod", "+lineage")


def load_average() -> float:
    """The machine's 1-minute load average (NaN where the OS does not tell it).

    Returns
    -------
    float
    """
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def raw_pyribs(iterations: int, seed: int) -> tuple[float, float, float]:
    """The raw pyribs loop, as pyribs' ``examples/sphere.py`` runs ``map_elites``.

    Parameters
    ----------
    iterations : int
        Ask/tell iterations of :data:`BATCH` solutions.
    seed : int
        Seed of the archive and of the emitters' ``SeedSequence``.

    Returns
    -------
    tuple of float
        ``(seconds, qd_score, coverage)``.
    """
    start = time.perf_counter()
    max_bound = DIM / 2 * BOUND
    bounds = [(-max_bound, max_bound), (-max_bound, max_bound)]
    archive = GridArchive(solution_dim=DIM, dims=(100, 100), ranges=bounds, seed=seed)
    emitters = [
        GaussianEmitter(archive, x0=np.zeros(DIM), sigma=0.5, batch_size=BATCH, seed=s)
        for s in np.random.SeedSequence(seed).spawn(1)
    ]
    scheduler = Scheduler(archive, emitters, None)
    metrics: dict[str, list[float]] = {"QD Score": [], "Coverage": []}
    for _ in range(1, iterations + 1):
        solutions = scheduler.ask()
        objectives, measures = sphere(solutions)
        scheduler.tell(objectives, measures)
        metrics["QD Score"].append(archive.stats.qd_score)
        metrics["Coverage"].append(archive.stats.coverage)
    seconds = time.perf_counter() - start
    return seconds, float(archive.stats.qd_score), float(archive.stats.coverage)


def qdmod_run(iterations: int, seed: int, lineage: bool) -> tuple[float, float, float]:
    """The same algorithm through :class:`qdmod.Optimizer`.

    Parameters
    ----------
    iterations : int
        Batches of :data:`BATCH` solutions.
    seed : int
        The run's seed.
    lineage : bool
        Also write every individual and membership event to an SQLite lineage store
        in a temporary directory (genomes not stored, the default for real vectors).

    Returns
    -------
    tuple of float
        ``(seconds, qd_score, coverage)``.
    """
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        strategy = qdmod.strategies.MapElites(
            selection="uniform", init_size=BATCH, batch_size=BATCH, p_crossover=0.0
        )
        opt = qdmod.Optimizer(strategy=strategy, task=qdmod.tasks.Sphere(dim=DIM), seed=seed,
                              run_dir=tmp, lineage=lineage)
        result = opt.run(evaluations=iterations * BATCH)
        opt.close()
        seconds = time.perf_counter() - start
    return seconds, float(result.archive.stats.qd_score), float(result.archive.stats.coverage)


def sphere_overhead_runs(iterations: int = 1000, repeats: int = 3,
                         seed: int = 1) -> pd.DataFrame:
    """The three loops ``repeats`` times, interleaved, after a two-iteration warm-up.

    Repeat ``r`` runs the loops in the order of :data:`LOOPS`, reversed when ``r`` is
    odd, so that no loop always runs right after another.

    Parameters
    ----------
    iterations : int
        Iterations (batches of :data:`BATCH`) of every run.
    repeats : int
        Rounds of the three loops; round ``r`` uses seed ``seed + 10 r``.
    seed : int
        Seed of the first round.

    Returns
    -------
    pandas.DataFrame
        One row per run: ``loop`` (one of :data:`LOOPS`), ``repeat``, ``seed``,
        ``iterations``, ``seconds``, ``qd_score``, ``coverage``, ``load`` (the 1-minute
        load average after the run).
    """
    raw_pyribs(2, seed)  # warm-up: the first run would pay for imports and caches
    qdmod_run(2, seed, lineage=True)
    loops = {"pyribs": lambda s: raw_pyribs(iterations, s),
             "qdmod": lambda s: qdmod_run(iterations, s, lineage=False),
             "+lineage": lambda s: qdmod_run(iterations, s, lineage=True)}
    rows = []
    for r in range(repeats):
        run_seed = seed + 10 * r
        for loop in (LOOPS if r % 2 == 0 else LOOPS[::-1]):
            seconds, qd_score, coverage = loops[loop](run_seed)
            rows.append({"loop": loop, "repeat": r, "seed": run_seed, "iterations": iterations,
                         "seconds": seconds, "qd_score": qd_score, "coverage": coverage,
                         "load": load_average()})
    return pd.DataFrame(rows)


def sphere_overhead_summary(runs: pd.DataFrame) -> dict[str, float]:
    """The figures of :func:`sphere_overhead_runs`: ratios within repeats, mean scores.

    Parameters
    ----------
    runs : pandas.DataFrame
        As returned by :func:`sphere_overhead_runs`.

    Returns
    -------
    dict
        ``ratio`` (qdmod / pyribs) and ``lineage_ratio`` (qdmod with lineage / pyribs):
        the median over repeats of the time ratio within a repeat; ``lineage_cost``
        (the median fraction added by lineage recording to qdmod's time);
        ``load_min`` and ``load_max`` (the 1-minute load average over the runs); and per
        loop ``seconds_<loop>`` (median), ``qd_score_<loop>``, ``qd_score_std_<loop>``,
        ``coverage_<loop>``, ``coverage_std_<loop>`` (mean and population standard
        deviation over repeats).
    """
    seconds = runs.pivot(index="repeat", columns="loop", values="seconds")
    out = {"ratio": float((seconds["qdmod"] / seconds["pyribs"]).median()),
           "lineage_ratio": float((seconds["+lineage"] / seconds["pyribs"]).median()),
           "lineage_cost": float((seconds["+lineage"] / seconds["qdmod"]).median() - 1),
           "load_min": float(runs["load"].min()), "load_max": float(runs["load"].max())}
    by_loop = runs.groupby("loop")
    for loop in LOOPS:
        group = by_loop.get_group(loop)
        out[f"seconds_{loop}"] = float(group["seconds"].median())
        for column in ("qd_score", "coverage"):
            out[f"{column}_{loop}"] = float(group[column].mean())
            out[f"{column}_std_{loop}"] = float(group[column].std(ddof=0))
    return out


def sphere_overhead_measurements(runs: pd.DataFrame) -> list[Measurement]:
    """The performance-table rows of :func:`sphere_overhead_runs`.

    Parameters
    ----------
    runs : pandas.DataFrame
        As returned by :func:`sphere_overhead_runs`.

    Returns
    -------
    list of Measurement
        Median wall times of the three loops, qdmod / pyribs time without and with
        lineage, the lineage cost, qdmod / pyribs QD-score and coverage, and the load
        average during the runs.
    """
    s = sphere_overhead_summary(runs)
    repeats = runs["repeat"].nunique()
    conditions = (f"{DIM}-D sphere, {int(runs['iterations'].iloc[0])} iterations x {BATCH}, "
                  f"median of {repeats}")
    ratios = f"{conditions} ratios within a repeat, interleaved"
    return [
        Measurement("sphere", f"raw pyribs loop: {conditions}", s["seconds_pyribs"], "s"),
        Measurement("sphere", f"qdmod MAP-Elites, no lineage: {conditions}",
                    s["seconds_qdmod"], "s"),
        Measurement("sphere", f"qdmod MAP-Elites with lineage: {conditions}",
                    s["seconds_+lineage"], "s"),
        Measurement("sphere", f"time qdmod / raw pyribs: {ratios}", s["ratio"], "x",
                    at_most(RATIO_TARGET)),
        Measurement("sphere", f"time qdmod with lineage / raw pyribs: {ratios}",
                    s["lineage_ratio"], "x", at_most(LINEAGE_RATIO_TARGET)),
        Measurement("sphere", f"lineage recording, added to qdmod's time: {ratios}",
                    100 * s["lineage_cost"], "%", at_most(100 * LINEAGE_TARGET)),
        Measurement("sphere", f"QD-score qdmod / raw pyribs: {conditions}",
                    s["qd_score_qdmod"] / s["qd_score_pyribs"], "x",
                    near(1.0, SCORE_TOLERANCE)),
        Measurement("sphere", f"coverage qdmod / raw pyribs: {conditions}",
                    s["coverage_qdmod"] / s["coverage_pyribs"], "x",
                    near(1.0, SCORE_TOLERANCE)),
        Measurement("sphere", f"load average (1 min), highest during the runs: {conditions}",
                    s["load_max"], ""),
    ]


def main() -> None:
    """Runs the three loops ``--repeats`` times, interleaved, and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print(f"load average at the start: {load_average():.2f}")
    runs = sphere_overhead_runs(args.iterations, args.repeats, args.seed)
    print(f"100-D sphere, {args.iterations} iterations x {BATCH} solutions, "
          f"{args.repeats} repeats (interleaved)")
    print(f"{'loop':8} {'seconds':>9} {'qd_score':>14} {'coverage':>9} {'load':>6}")
    for row in runs.itertuples():
        print(f"{row.loop:8} {row.seconds:9.2f} {row.qd_score:14.1f} {row.coverage:9.4f} "
              f"{row.load:6.2f}")
    s = sphere_overhead_summary(runs)
    print(f"time ratio qdmod / pyribs (median within repeats): {s['ratio']:.3f} "
          f"(target <= {RATIO_TARGET:g})")
    print(f"time ratio qdmod with lineage / pyribs: {s['lineage_ratio']:.3f} "
          f"(target <= {LINEAGE_RATIO_TARGET:g})")
    print(f"lineage recording cost: {100 * s['lineage_cost']:.1f}% of qdmod's time "
          f"(target <= {100 * LINEAGE_TARGET:.0f}%)")
    print(f"QD-score   pyribs {s['qd_score_pyribs']:.1f} +- {s['qd_score_std_pyribs']:.1f}   "
          f"qdmod {s['qd_score_qdmod']:.1f} +- {s['qd_score_std_qdmod']:.1f}   "
          f"ratio {s['qd_score_qdmod'] / s['qd_score_pyribs']:.4f} "
          f"(target 1 +- {100 * SCORE_TOLERANCE:g}%)")
    print(f"coverage   pyribs {s['coverage_pyribs']:.4f} +- {s['coverage_std_pyribs']:.4f}   "
          f"qdmod {s['coverage_qdmod']:.4f} +- {s['coverage_std_qdmod']:.4f}   "
          f"ratio {s['coverage_qdmod'] / s['coverage_pyribs']:.4f}")
    print(f"load average during the runs: {s['load_min']:.2f}-{s['load_max']:.2f}")


if __name__ == "__main__":
    main()
