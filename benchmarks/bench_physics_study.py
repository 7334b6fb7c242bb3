"""The study behind qdmod's physics settings: cost and exploit checks per candidate.

For each candidate setting (``qdmod.bench.perf.physics_study.CANDIDATES``): the cost per
1/240 s of simulated time on robots realising 10 modules with 5 servos (candidates timed
in turn on each robot), and the exploit checks of ``qdmod audit`` on random robots and
on the best robots of MAP-Elites runs evolved under that candidate.

Usage::

    python benchmarks/bench_physics_study.py [--candidates "100 it" "200 it" ...]
        [--robots 12] [--evaluations 800] [--sim-seconds 8] [--top 10] [--seed 11]
        [--runs 1] [--cost-robots 10] [--out DIR]

Writes ``DIR/study.csv`` and ``DIR/study.md`` (one row per candidate) and
``DIR/audit-LABEL.csv`` (one row per audited robot) when ``--out`` is given. Hours at
the default sizes on 2 cores. ``--summarise DIR`` rebuilds the study table from the
audits and ``costs.csv`` saved in DIR.

``--plans`` instead times the collision plans of
``qdmod.bench.perf.physics_study.PLANS`` (pruned pairs and merged pieces against none)
under the default physics, and ``--costs`` only the candidates' cost.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pandas as pd

from qdmod.bench.perf.physics_study import (
    CANDIDATES,
    candidate_row,
    physics_study,
    plan_costs,
    step_costs,
    study_markdown,
)


def slug(label: str) -> str:
    """A candidate's label as a file-name part."""
    return re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-")


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--candidates", nargs="+", default=list(CANDIDATES),
                        choices=list(CANDIDATES), metavar="LABEL")
    parser.add_argument("--robots", type=int, default=12, help="random robots audited")
    parser.add_argument("--evaluations", type=int, default=800,
                        help="evaluations of each MAP-Elites run")
    parser.add_argument("--sim-seconds", type=float, default=8.0,
                        help="measured time of the runs' evaluations (s)")
    parser.add_argument("--top", type=int, default=10, help="elites audited per run")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--runs", type=int, default=1, help="MAP-Elites runs per candidate")
    parser.add_argument("--cost-robots", type=int, default=10,
                        help="robots timed per candidate (0: skip the cost)")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--plans", action="store_true",
                        help="time the collision plans instead (--cost-robots robots)")
    parser.add_argument("--costs", action="store_true",
                        help="time the candidates only (--cost-robots robots)")
    parser.add_argument("--summarise", type=Path, default=None, metavar="DIR",
                        help="rebuild the study table from DIR's audits and costs.csv")
    args = parser.parse_args()
    if args.summarise is not None:
        costs_file = args.summarise / "costs.csv"
        costs = (pd.read_csv(costs_file).set_index("label") if costs_file.is_file()
                 else pd.DataFrame())
        rows = []
        for label in args.candidates:
            audits = args.summarise / f"audit-{slug(label)}.csv"
            if audits.is_file():
                cost = costs.loc[label].to_dict() if label in costs.index else None
                rows.append(candidate_row(label, CANDIDATES[label], pd.read_csv(audits), cost))
        study = pd.DataFrame(rows)
        study.to_csv(args.summarise / "study.csv", index=False)
        (args.summarise / "study.md").write_text(study_markdown(study))
        print(study_markdown(study))
        return
    if args.plans or args.costs:
        table = (plan_costs(args.cost_robots) if args.plans else
                 step_costs({label: CANDIDATES[label] for label in args.candidates},
                            args.cost_robots))
        print(table.to_string(index=False))
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            table.to_csv(args.out / ("plans.csv" if args.plans else "costs.csv"), index=False)
        return
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)

    def save(label: str, table: pd.DataFrame) -> None:
        print(f"{label}: {len(table)} robots audited", flush=True)
        if args.out is not None:
            table.to_csv(args.out / f"audit-{slug(label)}.csv", index=False)

    study = physics_study({label: CANDIDATES[label] for label in args.candidates},
                          args.robots, args.evaluations, args.sim_seconds, args.top,
                          args.seed, args.runs, args.cost_robots, on_candidate=save)
    with pd.option_context("display.width", 200, "display.max_columns", 40):
        print(study.drop(columns=["contact_erp"]).to_string(index=False))
    print(study_markdown(study))
    if args.out is not None:
        study.to_csv(args.out / "study.csv", index=False)
        (args.out / "study.md").write_text(study_markdown(study))


if __name__ == "__main__":
    main()
