"""Does the surrogate rank robots as the physics does? Spearman over 2 000 robots.

The surrogate task (:class:`qdmod.robots.SurrogateLocomotion`) replaces the PyBullet
simulation by a formula so the search and the genealogy can be studied at the paper's
budget. What it allows one to conclude depends on how well its fitness ranks robots as
the physics does. This study scores the same robots both ways:

* ``random``: robots as a run's initial population draws them (the task's
  ``random_one``), :data:`RANDOM` of them;
* ``elite``: the final populations of runs on the surrogate, MAP-Elites, NSGA-II and the
  GA at the paper's parameters (:data:`ELITE_RUNS` each, :data:`ELITE_EVALUATIONS`
  evaluations), the robots selection on the surrogate actually produces.

Each robot gets its surrogate fitness and its physics fitness (``Locomotion``, default
physics, 20 + 2 s, one start: the paper's protocol). The result is the Spearman rank
correlation overall, per source, and within each band of realised module count (robots
of one size compete for the same cells), with a scatter figure.

Resumable: robots are scored in chunks of :data:`CHUNK`, each appended to
``OUT/robots.csv`` as it finishes; a run again scores only what is missing. ``OUT`` gets
``robots.csv`` (with genomes), ``summary.json``, ``scatter.png`` and ``README.md``::

    python -m benchmarks.surrogate_physics --out benchmarks/results/surrogate-physics
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: Random robots scored.
RANDOM = 1400
#: Surrogate runs per strategy whose final populations are scored.
ELITE_RUNS = 3
#: Evaluations of each of those runs.
ELITE_EVALUATIONS = 3000
#: Robots scored under physics per chunk (one append to robots.csv).
CHUNK = 100
#: Bands of realised modules (inclusive bounds) for the within-band correlations.
BANDS = ((1, 4), (5, 8), (9, 12), (13, 20))
#: The top fraction :func:`selection` takes, as a selection on the surrogate would.
TOP = 0.1
#: The seed of the random robots (elite runs use their own seeds).
SEED = 2027


def candidates(seed: int = SEED, random_robots: int = RANDOM,
               elite_runs: int = ELITE_RUNS, elite_evaluations: int = ELITE_EVALUATIONS
               ) -> pd.DataFrame:
    """Every robot of the study, in a fixed shuffled order: ``source``, ``run``, ``genome``.

    The elites come from surrogate runs of each strategy at the paper's parameters, with
    batches of 50 and initial populations of 50 (MAP-Elites 250: five batches).
    """
    import qdmod
    from qdmod.paper import paper_task
    from qdmod.robots.encoding import to_json

    rows: list[dict[str, Any]] = []
    task = paper_task("map-elites", "surrogate")
    rng = np.random.default_rng(seed)
    rows += [{"source": "random", "run": "", "genome": to_json(
        task.representation.random_one(rng))} for _ in range(random_robots)]
    for strategy in ("map-elites", "nsga2", "ga"):
        for run in range(elite_runs):
            params: dict[str, Any] = {"batch_size": 50,
                                      "init_size": 250 if strategy == "map-elites" else 50}
            if strategy == "ga":
                params["elitism"] = 3  # 5 % of its population, as in the paper
            result = qdmod.Optimizer(strategy, paper_task(strategy, "surrogate"),
                                     seed=1000 + run, strategy_params=params
                                     ).run(elite_evaluations)
            rows += [{"source": "elite", "run": f"{strategy}-{run}",
                      "genome": to_json(genome)} for genome in result.population["genome"]]
    frame = pd.DataFrame(rows).drop_duplicates("genome", ignore_index=True)
    # random robots and elites interleaved, so that a study stopped early holds both
    order = np.random.default_rng(seed).permutation(len(frame))
    return frame.iloc[order].reset_index(drop=True)


def score(genomes: list[str], workers: int) -> pd.DataFrame:
    """Surrogate and physics fitness and the descriptors of ``genomes`` (JSON texts)."""
    from qdmod.evaluation.evaluator import Evaluator
    from qdmod.individuals import object_array
    from qdmod.paper import paper_task
    from qdmod.robots.encoding import from_json

    batch = object_array([from_json(text) for text in genomes])
    surrogate = paper_task("map-elites", "surrogate").evaluate(batch)
    physics = paper_task("map-elites", "locomotion")
    with Evaluator(physics, workers=workers) as evaluator:
        simulated = evaluator.evaluate(batch)
    names = list(physics.descriptor_space.names)
    return pd.DataFrame({
        "surrogate": surrogate.fitness, "physics": simulated.fitness,
        "status": simulated.status,
        **{name: simulated.descriptors[:, j] for j, name in enumerate(names)},
    })


def spearman(frame: pd.DataFrame) -> dict[str, Any]:
    """Spearman's rho (with its p-value and n) of surrogate against physics fitness."""
    from scipy.stats import spearmanr

    if len(frame) < 3:
        return {"n": len(frame), "rho": float("nan"), "p": float("nan")}
    result = spearmanr(frame["surrogate"], frame["physics"])
    return {"n": len(frame), "rho": float(result.statistic), "p": float(result.pvalue)}


def selection(frame: pd.DataFrame, top: float = TOP) -> dict[str, Any]:
    """What selecting on the surrogate picks, judged by the physics.

    ``pairs_same_order`` is the share of pairs of robots the two fitnesses order alike
    ((1 + Kendall's tau) / 2); ``top_overlap`` the share of the surrogate's top ``top``
    fraction that is also in the physics' top ``top`` fraction (``top`` by chance);
    ``top_physics_median`` and ``physics_median`` the physics fitness (m) of that top
    and of every robot.
    """
    from scipy.stats import kendalltau

    if len(frame) < 3:
        return {"n": len(frame)}
    surrogate, physics = frame["surrogate"], frame["physics"]
    picked = physics[surrogate >= surrogate.quantile(1.0 - top)]
    return {
        "n": len(frame), "top": top,
        "pairs_same_order": float((1.0 + kendalltau(surrogate, physics).statistic) / 2),
        "top_overlap": float((picked >= physics.quantile(1.0 - top)).mean()),
        "top_physics_median": float(picked.median()),
        "physics_median": float(physics.median()),
    }


def summarise(robots: pd.DataFrame) -> dict[str, Any]:
    """The correlations and what selection on the surrogate picks.

    Spearman overall, per source, per band of realised modules and per both;
    :func:`selection` overall and per source.
    """
    ok = robots[np.isfinite(robots["physics"]) & np.isfinite(robots["surrogate"])]
    modules = ok["rect_modules"] + ok["servo_modules"]  # the root counts as a Rect
    out: dict[str, Any] = {"robots": len(robots), "scored": len(ok),
                           "overall": spearman(ok), "by_source": {}, "by_band": {},
                           "selection": {"all": selection(ok), **{
                               source: selection(part)
                               for source, part in ok.groupby("source")}}}
    for source, part in ok.groupby("source"):
        out["by_source"][source] = spearman(part)
    for low, high in BANDS:
        band = ok[(modules >= low) & (modules <= high)]
        key = f"{low}-{high} modules"
        out["by_band"][key] = {"all": spearman(band), **{
            source: spearman(part) for source, part in band.groupby("source")}}
    return out


def scatter(robots: pd.DataFrame, path: Path) -> None:
    """Surrogate against physics fitness, random robots and elites apart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    for source, colour in (("random", "tab:grey"), ("elite", "tab:red")):
        part = robots[robots["source"] == source]
        ax.scatter(part["surrogate"], part["physics"], s=6, alpha=0.5, color=colour,
                   label=f"{source} ({len(part)})")
    ax.set_xlabel("surrogate fitness (a formula, no unit)")
    ax.set_ylabel("physics fitness (m walked in 20 s)")
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _rho(entry: dict[str, Any]) -> str:
    return f"{entry['rho']:.2f} (n = {entry['n']})" if entry["n"] >= 3 else "n < 3"


def conclusion(summary: dict[str, Any]) -> list[str]:
    """What the correlations allow one to conclude, worded from the numbers.

    Rank agreement across the whole sample is not the question a search asks: selection
    compares robots of one size band, and among elites. So the wording rests on the
    weakest of the overall, within-band and among-elite correlations, and on how much of
    the physics' top the surrogate's top holds.
    """
    overall = summary["overall"]["rho"]
    bands = [entry["all"]["rho"] for entry in summary["by_band"].values()
             if entry["all"]["n"] >= 30]
    weakest = min([overall, *bands, summary["by_source"].get(
        "elite", {"rho": overall})["rho"]])
    chosen = summary.get("selection", {})
    who = "surrogate-evolved elites" if "elite" in chosen else "robots"
    pick = chosen.get("elite") or chosen.get("all")
    lines = [f"Rank correlation {overall:.2f} over all robots, "
             f"{min(bands, default=overall):.2f} to {max(bands, default=overall):.2f} "
             "within a band of module count (the robots that compete for the same "
             "cells)."]
    if pick and "top_overlap" in pick:
        lines[0] += (
            f" Among the {pick['n']} {who}, the two fitnesses order "
            f"{pick['pairs_same_order']:.0%} of pairs alike; the surrogate's top "
            f"{pick['top']:.0%} walk {pick['top_physics_median']:.2f} m in median "
            f"under physics (every robot: {pick['physics_median']:.2f} m), and "
            f"{pick['top_overlap']:.0%} of them are in the physics' own top "
            f"{pick['top']:.0%} ({pick['top']:.0%} by chance).")
    lines += ["", "What it allows one to conclude: " + (
        "the surrogate ranks robots much as the physics does even within a size band "
        "and among elites, so a search that does well on it is likely to find robots "
        "that walk; its absolute values still mean nothing in metres."
        if weakest >= 0.8 else
        "selection on the surrogate points the way selection under physics does (its "
        "best robots walk further than most), but within a size band it only partly "
        "picks the robots the physics would pick. Findings on the surrogate are about "
        "the search algorithms and the genealogy on a landscape correlated with the "
        "robot task's (same descriptors, operators and reachable cells), not about "
        "which robots walk best: which strategy evolves the best *walking* robots, "
        "and by how much, can only be answered under physics."
        if weakest >= 0.4 else
        "the surrogate ranks robots only loosely as the physics does. Findings on the "
        "surrogate are about the search algorithms on a landscape of this shape, not "
        "about walking robots."), ""]
    return lines


def readme(summary: dict[str, Any], command: str) -> str:
    """``OUT/README.md``: the correlations and what they allow one to conclude."""
    lines = [
        "# The surrogate against the physics: Spearman rank correlation", "",
        f"Written by `{command}` (`benchmarks/surrogate_physics.py`). {summary['scored']} "
        f"of the {summary.get('planned', summary['robots'])} planned robots scored both "
        "by the surrogate task's formula and by PyBullet (default physics, 20 + 2 s, one "
        "start)" + ("" if summary["scored"] >= summary.get("planned", 0) else
                    ", so far: the study resumes where it stopped") + ". `robots.csv` "
        "has every robot scored with its genome, `candidates.csv` every planned one; "
        "`scatter.png` the scatter.", "",
        "| robots | all | random | elite |", "|---|---|---|---|",
        "| all sizes | " + " | ".join(
            _rho(summary["overall"] if k == "all" else summary["by_source"].get(
                k, {"n": 0})) for k in ("all", "random", "elite")) + " |",
    ]
    for band, entry in summary["by_band"].items():
        lines.append(f"| {band} | " + " | ".join(
            _rho(entry.get(k, {"n": 0})) for k in ("all", "random", "elite")) + " |")
    picks = {k: v for k, v in summary.get("selection", {}).items() if "top_overlap" in v}
    if picks:
        lines += ["", "What selecting the surrogate's top picks, judged by the physics:",
                  "", "| robots | pairs ordered alike | surrogate's top in physics' top "
                  "| physics median of that top (m) | physics median of all (m) |",
                  "|---|---|---|---|---|"]
        lines += [f"| {k} (n = {v['n']}) | {v['pairs_same_order']:.0%} | "
                  f"{v['top_overlap']:.0%} (chance {v['top']:.0%}) | "
                  f"{v['top_physics_median']:.3f} | {v['physics_median']:.3f} |"
                  for k, v in picks.items()]
    lines += ["", "![scatter](scatter.png)", "", *conclusion(summary)]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Scores the missing robots chunk by chunk, then writes the summary and figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path,
                        default=Path("benchmarks/results/surrogate-physics"))
    parser.add_argument("--random", type=int, default=RANDOM)
    parser.add_argument("--elite-runs", type=int, default=ELITE_RUNS)
    parser.add_argument("--elite-evaluations", type=int, default=ELITE_EVALUATIONS)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--summary-only", action="store_true",
                        help="summarise the robots scored so far, score nothing")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    # --summary-only writes what the scoring command would: it names that command
    command = "python -m benchmarks.surrogate_physics " + " ".join(
        a for a in (argv if argv is not None else sys.argv[1:]) if a != "--summary-only")
    plan_file = args.out / "candidates.csv"
    if plan_file.is_file():
        plan = pd.read_csv(plan_file, keep_default_na=False)
    else:
        plan = candidates(SEED, args.random, args.elite_runs, args.elite_evaluations)
        plan.to_csv(plan_file, index=False)
    robots_file = args.out / "robots.csv"
    done = pd.read_csv(robots_file, keep_default_na=False) if robots_file.is_file() else None
    start = 0 if done is None else len(done)
    for begin in range(len(plan) if args.summary_only else start, len(plan), CHUNK):
        chunk = plan.iloc[begin:begin + CHUNK].reset_index(drop=True)
        scored = pd.concat([chunk, score(list(chunk["genome"]), args.workers)], axis=1)
        scored.to_csv(robots_file, mode="a", header=begin == 0, index=False)
        print(f"scored {begin + len(chunk)} of {len(plan)}", flush=True)
    robots = pd.read_csv(robots_file, keep_default_na=False)
    robots[["surrogate", "physics"]] = robots[["surrogate", "physics"]].astype(float)
    summary = {**summarise(robots), "planned": len(plan)}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    scatter(robots, args.out / "scatter.png")
    (args.out / "README.md").write_text(readme(summary, command.strip()))
    print(json.dumps(summary["overall"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
