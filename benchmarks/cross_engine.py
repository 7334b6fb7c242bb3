"""Robots of one engine in the other: the cross-engine audit's data (issue 28, item 4).

Three parts, each resumable (a file in ``OUT`` each, written as it finishes):

* ``pybullet-elites.csv``: the top 10 of the four ordinary PyBullet runs at one sample
  per robot (committed in ``benchmarks/results/fitness-robustness/*-k1/elites.csv``
  with their PyBullet audit), each audited in MuJoCo under its default settings: the
  MuJoCo verdict and median over the audit's starts, and the ratio MuJoCo / PyBullet;
* ``mujoco-elites.csv``: the same four runs (:data:`benchmarks.fitness_robustness.RUNS`)
  made on MuJoCo, their top 10 audited in MuJoCo and in PyBullet
  (``audit_run(..., engine="other")``);
* ``random.csv``: :data:`RANDOM` random robots of the paper's initialisation, their
  robust fitness (the median of :data:`SAMPLES` starts, ``Locomotion(samples=3)``) in
  both engines, scored in chunks of :data:`CHUNK`.

``OUT/README.md`` (rewritten from whatever is there) gives, per direction, how many of
the robots that walk in their own engine walk in the other, the quantiles of the ratio
MuJoCo / PyBullet of robots that walk in both (the band of
:data:`qdmod.robots.cross_engine.MUJOCO_OVER_PYBULLET` is read from them), and the
Spearman rank correlation on the random robots::

    python -m benchmarks.cross_engine --out benchmarks/results/cross-engine
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

#: Random robots scored in both engines.
RANDOM = 1000
#: Starts of their robust fitness.
SAMPLES = 3
#: Robots per chunk appended to ``random.csv``.
CHUNK = 100
#: The seed of the random robots.
SEED = 2028
#: Elites per run.
TOP = 10
#: Where the PyBullet runs' elites are committed.
PYBULLET_RUNS = Path("benchmarks/results/fitness-robustness")
#: The MuJoCo settings' study's audit of its chosen settings.
MUJOCO_STUDY = Path("benchmarks/results/mujoco-study/audit-stiff-contacts.csv")


def audit_in(genome_json: str, settings, recorded: float = math.nan) -> dict:
    """One robot's audit row under ``settings`` (of either engine)."""
    from qdmod.robots.audit import audit_robot
    from qdmod.robots.encoding import from_json

    return audit_robot(from_json(genome_json), settings, recorded=recorded).row()


def pybullet_elites(out: Path) -> pd.DataFrame:
    """The PyBullet runs' elites audited in MuJoCo (``OUT/pybullet-elites.csv``)."""
    from qdmod.robots.cross_engine import cross_engine_row
    from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS

    rows = []
    for folder in sorted(PYBULLET_RUNS.glob("*-k1")):
        elites = pd.read_csv(folder / "elites.csv")
        for elite in elites.to_dict("records"):
            # the study's first runs named the column audit_median
            median = elite.get("audit_median_fitness", elite.get("audit_median"))
            own = {"median_fitness": median,
                   "verdict": elite["verdict"], "why": elite["why"],
                   "trusted": elite["verdict"] == "walks"}
            other = audit_in(elite["genome"], DEFAULT_MUJOCO_PHYSICS)
            joined = cross_engine_row(own, other, "mujoco")
            rows.append({"run": folder.name, "id": elite["id"],
                         "recorded": elite["recorded"],
                         **{k: v for k, v in joined.items() if k != "trusted"},
                         "mujoco_over_pybullet": joined["engine_ratio"],
                         "genome": elite["genome"]})
        print(f"pybullet-elites: {folder.name} done", flush=True)
    table = pd.DataFrame(rows)
    table.to_csv(out / "pybullet-elites.csv", index=False)
    return table


def mujoco_elites(out: Path, workers: int = 2) -> pd.DataFrame:
    """The same four runs on MuJoCo, their top 10 audited in both engines."""
    import qdmod
    from benchmarks.fitness_robustness import RUNS
    from qdmod.paper import paper_task
    from qdmod.robots.audit import audit_run

    part = out / "mujoco-elites.csv"
    done = pd.read_csv(part) if part.is_file() else pd.DataFrame()
    tables = [done] if len(done) else []
    with tempfile.TemporaryDirectory() as scratch:
        for name, (strategy, evaluations, batch, init, seed) in RUNS.items():
            if len(done) and name in set(done["run"]):
                continue
            run_dir = Path(scratch) / name
            task = paper_task(strategy, engine="mujoco")
            start = time.perf_counter()
            with qdmod.Optimizer(strategy, task, seed=seed, workers=workers,
                                 run_dir=run_dir, strategy_params={
                                     "batch_size": batch, "init_size": init}) as opt:
                opt.run(evaluations=evaluations).save(run_dir)
            table = audit_run(run_dir, top=TOP, workers=workers, engine="other")
            table.insert(0, "run", name)
            table["mujoco_over_pybullet"] = 1.0 / table["engine_ratio"]
            tables.append(table)
            pd.concat(tables, ignore_index=True).to_csv(part, index=False)
            print(f"mujoco-elites: {name} done in {time.perf_counter() - start:.0f} s",
                  flush=True)
    return pd.concat(tables, ignore_index=True) if tables else done


def random_robots(out: Path, robots: int = RANDOM, workers: int = 2) -> pd.DataFrame:
    """Random robots' robust fitness in both engines, chunk by chunk."""
    import qdmod
    from qdmod.individuals import object_array
    from qdmod.robots.encoding import to_json
    from qdmod.robots.locomotion import Locomotion

    part = out / "random.csv"
    done = pd.read_csv(part) if part.is_file() else pd.DataFrame(columns=["index"])
    representation = Locomotion().representation
    rng = np.random.default_rng(SEED)
    genomes = [representation.random_one(rng) for _ in range(robots)]
    tasks = {engine: Locomotion(engine=engine, samples=SAMPLES)
             for engine in ("pybullet", "mujoco")}
    for first in range(len(done), robots, CHUNK):
        chunk = genomes[first:first + CHUNK]
        scored = {}
        for engine, task in tasks.items():
            with qdmod.evaluation.Evaluator(task, workers=workers) as pool:
                scored[engine] = pool.evaluate(object_array(chunk))
        rows = pd.DataFrame({
            "index": np.arange(first, first + len(chunk)),
            "modules": [sum(scored["pybullet"].descriptors[i]) for i in range(len(chunk))],
            "pybullet": scored["pybullet"].fitness, "mujoco": scored["mujoco"].fitness,
            "pybullet_status": scored["pybullet"].status,
            "mujoco_status": scored["mujoco"].status,
            "genome": [to_json(g) for g in chunk]})
        rows.to_csv(part, mode="a", header=not part.is_file() or first == 0, index=False)
        print(f"random: {first + len(chunk)} of {robots}", flush=True)
    return pd.read_csv(part)


def rejudge(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with ``engine_specific`` and ``verdict`` recomputed under today's band.

    The rows keep both engines' medians and verdicts, so a table written under another
    band (:data:`~qdmod.robots.cross_engine.MUJOCO_OVER_PYBULLET`) is judged again.
    """
    from qdmod.robots.cross_engine import cross_engine_row

    def text(value: object) -> str:  # an empty CSV cell reads back as NaN
        return value if isinstance(value, str) else ""

    rows = []
    for row in table.to_dict("records"):
        own = {"median_fitness": row["median_fitness"], "verdict": row["own_verdict"],
               "why": text(row.get("why")), "trusted": row["own_verdict"] == "walks"}
        other = {"median_fitness": row["other_median_fitness"],
                 "verdict": row["other_verdict"], "why": text(row.get("other_why")),
                 "spread": row.get("other_spread")}
        joined = cross_engine_row(own, other, row["other_engine"])
        rows.append({**row, "engine_specific": joined["engine_specific"],
                     "verdict": joined["verdict"]})
    return pd.DataFrame(rows)


def walking(table: pd.DataFrame, side: str) -> pd.Series:
    """Rows whose robot walks in engine ``side`` ("own" or "other").

    The audit's verdict *walks* means that every check passed, even for a robot that
    hardly moves; walking here also needs a median over
    :data:`~qdmod.robots.audit_rules.FITNESS_FLOOR`.
    """
    from qdmod.robots.audit_rules import FITNESS_FLOOR

    median = table["median_fitness" if side == "own" else "other_median_fitness"]
    return (table[f"{side}_verdict"] == "walks") & (median > FITNESS_FLOOR)


def walks_in_other(table: pd.DataFrame) -> str:
    """How many of the robots that walk in their own engine walk in the other."""
    own = walking(table, "own")
    both = own & walking(table, "other")
    return f"{int(both.sum())} of {int(own.sum())}"


def band_evidence(elites_in_both: pd.Series, study: Path = MUJOCO_STUDY) -> str:
    """The paragraph saying how well the band fits the robots that walk in both engines.

    ``elites_in_both`` are the MuJoCo / PyBullet ratios of this study's elites that walk
    in both engines; the MuJoCo study's elites (``study``) that walk in MuJoCo and move
    over :data:`~qdmod.robots.audit_rules.FITNESS_FLOOR` in PyBullet are added to them.
    """
    from qdmod.robots.audit_rules import FITNESS_FLOOR
    from qdmod.robots.cross_engine import MUJOCO_OVER_PYBULLET

    low, high = MUJOCO_OVER_PYBULLET
    parts = [elites_in_both.to_numpy(dtype=float)]
    if study.is_file():
        table = pd.read_csv(study)
        walking = table[(table["source"] == "elite") & (table["verdict"] == "walks")
                        & (table["pybullet_median"] > FITNESS_FLOOR)]
        parts.append((walking["median_fitness"] / walking["pybullet_median"]).to_numpy())
    ratios = np.concatenate(parts)
    ratios = ratios[np.isfinite(ratios)]
    if not len(ratios):
        return "No robot walks in both engines yet: the band is not checked."
    inside = int(((ratios >= low) & (ratios <= high)).sum())
    return (f"The band of `qdmod.robots.cross_engine.MUJOCO_OVER_PYBULLET` ({low:g} to "
            f"{high:g}) against the robots that walk in both engines (the elites above, and "
            f"the elites of the MuJoCo study, `{study}`, that walk in MuJoCo and move over "
            f"{FITNESS_FLOOR * 100:g} cm in PyBullet): {len(ratios)} robots, ratios "
            f"{ratios.min():.2f} to {ratios.max():.2f}, median {np.median(ratios):.2f}, "
            f"**{inside} inside** ({inside / len(ratios):.0%}).")


def readme(out: Path) -> str:
    """``OUT/README.md`` from the parts there."""
    from qdmod.robots.audit_rules import FITNESS_FLOOR
    from qdmod.robots.cross_engine import MUJOCO_OVER_PYBULLET

    low, high = MUJOCO_OVER_PYBULLET
    lines = ["# Robots of one engine in the other", "",
             "`python -m benchmarks.cross_engine --out benchmarks/results/cross-engine` "
             "(issue 28, item 4). Both engines at their default settings; audits as "
             "`qdmod audit --engine other`. Engine-specific counts are judged with "
             f"today's band, MuJoCo / PyBullet {low:g} to {high:g}. A robot *walks* in "
             "an engine when its audit there passes every check (verdict `walks`) and its "
             f"median over the audit's starts is over {FITNESS_FLOOR * 100:g} cm.", ""]
    ratios = []
    for name, label in (("pybullet-elites", "PyBullet runs' elites in MuJoCo"),
                        ("mujoco-elites", "MuJoCo runs' elites in PyBullet")):
        path = out / f"{name}.csv"
        if not path.is_file():
            lines += [f"- {label}: not run yet", ""]
            continue
        table = rejudge(pd.read_csv(path))
        in_both = table[walking(table, "own") & walking(table, "other")]
        ratios.append(in_both["mujoco_over_pybullet"])
        q = in_both["mujoco_over_pybullet"].quantile([0.05, 0.5, 0.95])
        lines += [f"- {label}: {len(table)} elites of {table['run'].nunique()} runs; "
                  f"own verdicts {table['own_verdict'].value_counts().to_dict()}; "
                  f"**{walks_in_other(table)}** that walk in their own engine walk in the "
                  f"other; MuJoCo / PyBullet median of those that walk in both: 5 % "
                  f"{q[0.05]:.2f}, median {q[0.5]:.2f}, 95 % {q[0.95]:.2f}; "
                  f"engine-specific: {int(table['engine_specific'].sum())}", ""]
    path = out / "random.csv"
    if path.is_file():
        table = pd.read_csv(path)
        ok = table[(table["pybullet_status"] == "ok") & (table["mujoco_status"] == "ok")]
        rho = spearmanr(ok["pybullet"], ok["mujoco"]).statistic
        moving = ok[(ok["pybullet"] > 0.02) & (ok["mujoco"] > 0.02)]
        q = (moving["mujoco"] / moving["pybullet"]).quantile([0.05, 0.5, 0.95])
        lines += [f"- Random robots: {len(table)} scored, {len(ok)} ok in both; Spearman "
                  f"rank correlation of robust fitness (median of {SAMPLES} starts) "
                  f"**{rho:.2f}**; MuJoCo / PyBullet of the {len(moving)} that move over "
                  f"2 cm in both: 5 % {q[0.05]:.2f}, median {q[0.5]:.2f}, 95 % "
                  f"{q[0.95]:.2f}", ""]
    if ratios:
        pooled = pd.concat(ratios)
        if len(pooled):
            q = pooled.quantile([0.05, 0.95])
            lines += [f"Elites that walk in both engines, pooled ({len(pooled)}): MuJoCo / "
                      f"PyBullet from {q[0.05]:.2f} (5 %) to {q[0.95]:.2f} (95 %).", ""]
    lines += [band_evidence(pd.concat(ratios) if ratios else pd.Series(dtype=float)), ""]
    text = "\n".join(lines)
    (out / "README.md").write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    """Runs the missing parts and rewrites the README."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--parts", nargs="+", default=["pybullet-elites", "mujoco-elites",
                                                       "random"])
    parser.add_argument("--random", type=int, default=RANDOM)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--summary-only", action="store_true")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.summary_only:
        if "pybullet-elites" in args.parts and not (args.out / "pybullet-elites.csv").is_file():
            pybullet_elites(args.out)
        if "mujoco-elites" in args.parts:
            mujoco_elites(args.out, args.workers)
        if "random" in args.parts:
            random_robots(args.out, args.random, args.workers)
    print(readme(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
