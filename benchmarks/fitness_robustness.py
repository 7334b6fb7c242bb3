"""Does a recorded fitness hold? Four ordinary runs, their top 10, at k = 1 and k = 3.

The study of issue 26, redone at the current settings:

* four runs as a user makes them (the README's ``make run``, seed 1; and MAP-Elites,
  NSGA-II and the GA at seed 2, :data:`RUNS`), each once with the paper's one sample
  per robot and once with the median of ``k`` starts (``Locomotion(samples=k)``);
* each run's top 10 re-evaluated from 5 fresh starts 1 mm apart
  (:mod:`qdmod.robots.reevaluate`): *reproduced* when the median is within 10 % (or
  2 cm) of the recorded fitness;
* each of them audited (:mod:`qdmod.robots.audit`): walks, chaotic, lucky start,
  numerics-sensitive or exploit;
* the cost of ``k``: the same robots evaluated in-process with one sample and on 2
  workers with ``k``, in alternating rounds.

Each finished run is written to ``OUT/RUN-kK/`` (``elites.csv`` with genomes,
``summary.json``) at once, and a run already there is skipped, so the study resumes
from whatever is committed; ``OUT/README.md`` is rewritten from what is there after
every run. Run folders (with their lineage) go to a scratch folder, not to ``OUT``::

    python -m benchmarks.fitness_robustness --out benchmarks/results/fitness-robustness
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: The runs: name -> (strategy, evaluations, batch size, initial population, seed).
RUNS: dict[str, tuple[str, int, int, int, int]] = {
    "make-run": ("map-elites", 300, 50, 100, 1),
    "map-elites-seed2": ("map-elites", 300, 50, 100, 2),
    "nsga2-seed2": ("nsga2", 200, 50, 100, 2),
    "ga-seed2": ("ga", 200, 100, 100, 2),
}
#: Elites per run re-evaluated and audited.
TOP = 10
#: Fresh starts of the re-evaluation.
FRESH = 5
#: Target: fraction of top-10 elites reproduced at k = 3.
TARGET = 0.9


def study_run(name: str, samples: int, out: Path, scratch: Path, workers: int = 2
              ) -> dict[str, Any]:
    """Runs, re-evaluates and audits one run; writes ``out/NAME-kK/``; its summary."""
    import qdmod
    from qdmod.paper import paper_task
    from qdmod.robots.audit import audit_run
    from qdmod.robots.encoding import to_json
    from qdmod.robots.reevaluate import reevaluate_run

    strategy, evaluations, batch, init, seed = RUNS[name]
    folder = out / f"{name}-k{samples}"
    run_dir = scratch / folder.name
    task = paper_task(strategy, samples=samples)
    start = time.perf_counter()
    with qdmod.Optimizer(strategy, task, seed=seed, workers=workers, run_dir=run_dir,
                         strategy_params={"batch_size": batch, "init_size": init}) as opt:
        result = opt.run(evaluations=evaluations)
        result.save(run_dir)
    run_seconds = time.perf_counter() - start
    fresh = reevaluate_run(run_dir, samples=FRESH, top=TOP, workers=workers).table
    audit = audit_run(run_dir, top=TOP, workers=workers)
    population = result.population.set_index("id")
    audited = audit.drop(columns=["recorded"]).rename(
        columns=lambda c: c if c in ("id", "verdict", "why") else f"audit_{c}")
    elites = fresh.merge(audited, on="id")
    elites["genome"] = [to_json(population.loc[i, "genome"]) for i in elites["id"]]
    summary = {
        "run": name, "strategy": strategy, "samples": samples, "seed": seed,
        "evaluations": evaluations, "batch_size": batch, "init_size": init,
        "workers": workers, "run_seconds": run_seconds,
        "seconds_per_evaluation": run_seconds / evaluations,
        "physics": task.physics.describe(),
        "reproduced": int(elites["reproduced"].sum()), "elites": len(elites),
        "winner_recorded": float(elites["recorded"].iloc[0]),
        "winner_median": float(elites["median"].iloc[0]),
        "winner_reproduced": bool(elites["reproduced"].iloc[0]),
        "verdicts": {str(k): int(v) for k, v in elites["verdict"].value_counts().items()},
        "command": f"python -m benchmarks.fitness_robustness --runs {name} --samples "
                   f"{samples} --workers {workers}",
    }
    folder.mkdir(parents=True, exist_ok=True)
    elites.to_csv(folder / "elites.csv", index=False)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def cost_of_samples(samples: int, robots: int = 12, rounds: int = 2, workers: int = 2,
                    seed: int = 0) -> dict[str, float]:
    """Seconds per robot: one sample in-process, ``samples`` on ``workers`` workers.

    The same random robots (realised sizes 4 to 14, half servos, 20 + 2 s), the two
    ways in alternating rounds; each figure is the best round. Also one robot alone
    with ``samples`` on the workers: only a split by samples uses them both.
    """
    from benchmarks.random_robots import realised_robot
    from qdmod.evaluation.evaluator import Evaluator
    from qdmod.robots.locomotion import Locomotion

    rng = np.random.default_rng(seed)
    genomes = np.empty(robots, dtype=object)
    genomes[:] = [realised_robot(rng, int(n), int(n) // 2)
                  for n in np.linspace(4, 14, robots).round()]
    one, many = Locomotion(), Locomotion(samples=samples)
    times: dict[str, list[float]] = {"one": [], "many": [], "alone": []}
    with Evaluator(many, workers=workers) as pool:
        pool.evaluate(genomes[:2])                     # workers started and warm
        for _ in range(rounds):
            start = time.perf_counter()
            one.evaluate(genomes)
            times["one"].append((time.perf_counter() - start) / robots)
            start = time.perf_counter()
            pool.evaluate(genomes)
            times["many"].append((time.perf_counter() - start) / robots)
            start = time.perf_counter()
            pool.evaluate(genomes[-1:])
            times["alone"].append(time.perf_counter() - start)
    single = min(times["one"])
    return {"samples": samples, "workers": workers, "robots": robots,
            "load_average": os.getloadavg()[0],
            "one_sample_s": single, "k_samples_on_workers_s": min(times["many"]),
            "ratio": min(times["many"]) / single,
            "largest_robot_alone_s": min(times["alone"])}


def write_readme(out: Path) -> Path:
    """``out/README.md`` from every run folder in ``out`` (and ``cost.json``).

    Also ``out/study.md``, the same without its title, which the docs include.
    """
    from qdmod.analysis.report import markdown_table

    summaries = [json.loads(p.read_text()) for p in sorted(out.glob("*/summary.json"))]
    lines = ["# Fitness robustness: does a recorded fitness hold?", "",
             "Written by `python -m benchmarks.fitness_robustness` (module docstring) "
             f"from the {len(summaries)} of {2 * len(RUNS)} runs present. Each run's "
             f"top {TOP} elites: re-evaluated from {FRESH} fresh starts 1 mm apart "
             "(*reproduced*: median within 10 % or 2 cm of the recorded fitness) and "
             "audited (`qdmod audit` verdicts). Per run: `RUN-kK/elites.csv` (with "
             "genomes) and `summary.json`.", ""]
    if summaries:
        frame = pd.DataFrame([{
            "run": s["run"], "k": s["samples"],
            "reproduced": f"{s['reproduced']} / {s['elites']}",
            "winner recorded m": round(s["winner_recorded"], 4),
            "winner median m": round(s["winner_median"], 4),
            "winner reproduced": s["winner_reproduced"],
            **{v: s["verdicts"].get(v, 0) for v in
               ("walks", "chaotic", "lucky start", "numerics-sensitive", "exploit")},
            "s / evaluation": round(s["seconds_per_evaluation"], 3)}
            for s in summaries])
        lines += [markdown_table(frame), ""]
        for k, group in frame.groupby("k"):
            done = sum(s["reproduced"] for s in summaries if s["samples"] == k)
            total = sum(s["elites"] for s in summaries if s["samples"] == k)
            winners = int(group["winner reproduced"].sum())
            lines.append(f"- k = {k}: {done} of {total} elites reproduced "
                         f"({100 * done / max(total, 1):.0f} %; target at k = 3: "
                         f"{100 * TARGET:.0f} %), {winners} of {len(group)} run winners.")
        lines.append("")
    cost = out / "cost.json"
    if cost.is_file():
        c = json.loads(cost.read_text())
        lines += [f"Cost of k = {c['samples']} on {c['workers']} workers: "
                  f"{c['k_samples_on_workers_s']:.3f} s per robot against "
                  f"{c['one_sample_s']:.3f} s for one sample in one process "
                  f"({c['ratio']:.2f}x; {c['robots']} random robots, 20 + 2 s, best of "
                  "alternating rounds); the largest robot alone, its samples split over "
                  f"the workers: {c['largest_robot_alone_s']:.3f} s (load average "
                  f"{c.get('load_average', float('nan')):.1f} at the end).", ""]
    present = {(s["run"], s["samples"]) for s in summaries}
    missing = [f"{name} (k = {k})" for name in RUNS for k in (1, 3) if (name, k) not in present]
    if missing:
        lines += [f"Not yet run: {', '.join(missing)}. `python -m "
                  "benchmarks.fitness_robustness` runs them (each finished run is written "
                  "at once; those present are skipped).", ""]
    body = "\n".join(lines[2:])
    (out / "study.md").write_text(body)            # included by docs/robot-benchmark.md
    path = out / "README.md"
    path.write_text(lines[0] + "\n\n" + body)
    return path


def main(argv: list[str] | None = None) -> int:
    """Runs the study's missing runs (and the cost measurement) and writes the README."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path,
                        default=Path("benchmarks/results/fitness-robustness"))
    parser.add_argument("--runs", nargs="+", choices=list(RUNS), default=list(RUNS))
    parser.add_argument("--samples", nargs="+", type=int, default=[1, 3])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cost", action="store_true", help="also measure the cost of k")
    parser.add_argument("--scratch", type=Path, default=None,
                        help="where run folders go (default: a temporary folder)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    scratch = args.scratch or Path(tempfile.mkdtemp(prefix="qdmod-robustness-"))
    if args.cost and not (args.out / "cost.json").is_file():
        cost = cost_of_samples(max(args.samples), workers=args.workers)
        (args.out / "cost.json").write_text(json.dumps(cost, indent=2) + "\n")
        write_readme(args.out)
        print(f"cost: {cost}", flush=True)
    for name in args.runs:          # both k of a run before the next run
        for samples in args.samples:
            if (args.out / f"{name}-k{samples}" / "summary.json").is_file():
                print(f"{name} k={samples}: already there", flush=True)
                continue
            summary = study_run(name, samples, args.out, scratch, args.workers)
            write_readme(args.out)
            print(f"{name} k={samples}: {summary['reproduced']} of {summary['elites']} "
                  f"reproduced, verdicts {summary['verdicts']}", flush=True)
    print(write_readme(args.out).read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
