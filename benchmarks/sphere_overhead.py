"""Optimizer overhead: qdmod's MAP-Elites against a raw pyribs loop on the 100-D sphere.

Both run pyribs' sphere-example MAP-Elites configuration (GridArchive 100 x 100,
GaussianEmitter sigma 0.5, x0 = 0, 540 solutions per iteration, no crossover) for the
same number of iterations, in one process, one after the other. qdmod additionally keeps
an id, parents, birth and operator for every individual and records metrics after every
batch; it runs once without and once with its SQLite lineage store.

Usage::

    python -m benchmarks.sphere_overhead [--iterations 1000] [--repeats 3] [--seed 1]

Prints the wall times, the ratio to pyribs, the cost of lineage recording, QD-scores
and coverages. Targets: QD-scores equal within noise; qdmod at most 1.5x the raw
loop's time; lineage recording at most 30 % on top. ``qdmod bench perf --only sphere``
measures the same in the suite's table.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import pandas as pd
from ribs.archives import GridArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler

import qdmod
from benchmarks.measurement import Measurement, at_most, near
from qdmod.tasks.sphere import sphere

DIM = 100
BATCH = 540
#: Targets: qdmod's time at most this many times the raw loop's; lineage recording at
#: most this fraction on top of qdmod's time.
RATIO_TARGET = 1.5
LINEAGE_TARGET = 0.30
#: Target: qdmod's QD-score and coverage within this relative tolerance of pyribs'.
SCORE_TOLERANCE = 0.05
#: The three loops of :func:`sphere_overhead_runs`, in the order they run.
LOOPS = ("pyribs", "qdmod", "+lineage")


def raw_pyribs(iterations: int, seed: int) -> tuple[float, float, float]:
    """The raw pyribs loop.

    Parameters
    ----------
    iterations : int
        Ask/tell iterations of :data:`BATCH` solutions.
    seed : int
        Seed of the archive (the emitter gets ``seed + 1``).

    Returns
    -------
    tuple of float
        ``(seconds, qd_score, coverage)``.
    """
    start = time.perf_counter()
    bound = DIM / 2 * 5.12
    archive = GridArchive(
        solution_dim=DIM, dims=(100, 100), ranges=[(-bound, bound)] * 2, seed=seed
    )
    emitter = GaussianEmitter(
        archive, sigma=0.5, x0=np.zeros(DIM), batch_size=BATCH, seed=seed + 1
    )
    scheduler = Scheduler(archive, [emitter])
    for _ in range(iterations):
        solutions = scheduler.ask()
        objectives, measures = sphere(solutions)
        scheduler.tell(objectives, measures)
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
    """The three loops ``repeats`` times, alternating, after a two-iteration warm-up.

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
        ``iterations``, ``seconds``, ``qd_score``, ``coverage``.
    """
    raw_pyribs(2, seed)  # warm-up: the first run would pay for imports and caches
    qdmod_run(2, seed, lineage=True)
    rows = []
    for r in range(repeats):
        run_seed = seed + 10 * r
        runs = {"pyribs": raw_pyribs(iterations, run_seed),
                "qdmod": qdmod_run(iterations, run_seed, lineage=False),
                "+lineage": qdmod_run(iterations, run_seed, lineage=True)}
        for loop, (seconds, qd_score, coverage) in runs.items():
            rows.append({"loop": loop, "repeat": r, "seed": run_seed, "iterations": iterations,
                         "seconds": seconds, "qd_score": qd_score, "coverage": coverage})
    return pd.DataFrame(rows)


def sphere_overhead_summary(runs: pd.DataFrame) -> dict[str, float]:
    """The figures of :func:`sphere_overhead_runs`: ratios of median times, mean scores.

    Parameters
    ----------
    runs : pandas.DataFrame
        As returned by :func:`sphere_overhead_runs`.

    Returns
    -------
    dict
        ``ratio`` (qdmod / pyribs median seconds), ``lineage_cost`` (fraction added by
        lineage recording to qdmod's median seconds), and per loop ``seconds_<loop>``
        (median), ``qd_score_<loop>``, ``qd_score_std_<loop>``, ``coverage_<loop>``,
        ``coverage_std_<loop>`` (mean and population standard deviation over repeats).
    """
    by_loop = runs.groupby("loop")
    median = by_loop["seconds"].median()
    out = {"ratio": median["qdmod"] / median["pyribs"],
           "lineage_cost": median["+lineage"] / median["qdmod"] - 1}
    for loop in LOOPS:
        group = by_loop.get_group(loop)
        out[f"seconds_{loop}"] = float(median[loop])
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
        Median wall times of the three loops, qdmod / pyribs time, the lineage cost,
        and qdmod / pyribs QD-score and coverage.
    """
    s = sphere_overhead_summary(runs)
    repeats = runs["repeat"].nunique()
    conditions = (f"{DIM}-D sphere, {int(runs['iterations'].iloc[0])} iterations x {BATCH}, "
                  f"median of {repeats}")
    return [
        Measurement("sphere", f"raw pyribs loop: {conditions}", s["seconds_pyribs"], "s"),
        Measurement("sphere", f"qdmod MAP-Elites, no lineage: {conditions}",
                    s["seconds_qdmod"], "s"),
        Measurement("sphere", f"qdmod MAP-Elites with lineage: {conditions}",
                    s["seconds_+lineage"], "s"),
        Measurement("sphere", f"time qdmod / raw pyribs: {conditions}", s["ratio"], "x",
                    at_most(RATIO_TARGET)),
        Measurement("sphere", f"lineage recording, added to qdmod's time: {conditions}",
                    100 * s["lineage_cost"], "%", at_most(100 * LINEAGE_TARGET)),
        Measurement("sphere", f"QD-score qdmod / raw pyribs: {conditions}",
                    s["qd_score_qdmod"] / s["qd_score_pyribs"], "x",
                    near(1.0, SCORE_TOLERANCE)),
        Measurement("sphere", f"coverage qdmod / raw pyribs: {conditions}",
                    s["coverage_qdmod"] / s["coverage_pyribs"], "x",
                    near(1.0, SCORE_TOLERANCE)),
    ]

def main() -> None:
    """Runs both loops ``--repeats`` times, alternating, and prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    runs = sphere_overhead_runs(args.iterations, args.repeats, args.seed)
    print(f"100-D sphere, {args.iterations} iterations x {BATCH} solutions, "
          f"{args.repeats} repeats (alternating)")
    print(f"{'loop':8} {'seconds':>9} {'qd_score':>14} {'coverage':>9}")
    for row in runs.itertuples():
        print(f"{row.loop:8} {row.seconds:9.2f} {row.qd_score:14.1f} {row.coverage:9.4f}")
    s = sphere_overhead_summary(runs)
    print(f"median time ratio qdmod / pyribs: {s['ratio']:.3f} (target <= {RATIO_TARGET:g})")
    print(f"lineage recording cost: {100 * s['lineage_cost']:.1f}% of qdmod's time "
          f"(target <= {100 * LINEAGE_TARGET:.0f}%)")
    print(f"QD-score   pyribs {s['qd_score_pyribs']:.1f} +- {s['qd_score_std_pyribs']:.1f}   "
          f"qdmod {s['qd_score_qdmod']:.1f} +- {s['qd_score_std_qdmod']:.1f}")
    print(f"coverage   pyribs {s['coverage_pyribs']:.4f} +- {s['coverage_std_pyribs']:.4f}   "
          f"qdmod {s['coverage_qdmod']:.4f} +- {s['coverage_std_qdmod']:.4f}")


if __name__ == "__main__":
    main()
