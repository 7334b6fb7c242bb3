"""Analyse a finished run: stepping-stone metrics and the ancestry of its best robot.

Every run records its genealogy (`lineage.sqlite`: every individual, its parents and
when it entered and left the archive). From it, `qdmod.analysis` computes the paper's
stepping-stone metrics for each member of the final population (number of ancestors,
age, ancestry coverage and ancestry QD-score), their population means over the run, and
draws the ancestry tree of one individual beside its path through the archive.

    python examples/analyse_run.py [OUT_DIR] [RUN_DIR]
    QDMOD_EXAMPLE_BUDGET=smoke python examples/analyse_run.py [OUT_DIR]

RUN_DIR is a run directory with a lineage, e.g. `runs/quickstart-DATE` from `make run`.
Without one, the script first makes a MAP-Elites run on the robot task in OUT_DIR/run
(600 robots on 2 processes; 100 short ones at the smoke budget). Writes
OUT_DIR/ancestry.png and OUT_DIR/ancestry_over_time.csv (default OUT_DIR:
`runs/examples/analysis`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import qdmod
from qdmod.analysis import (
    ancestry_graph,
    ancestry_over_time,
    descriptor_space,
    load_run,
    population_ancestry,
)
from qdmod.analysis.figures import ancestry_tree, save_figure
from qdmod.paper import paper_task

SMOKE = os.environ.get("QDMOD_EXAMPLE_BUDGET") == "smoke"


def make_run(run_dir: Path) -> None:
    """A MAP-Elites run on flat ground, saved to ``run_dir``."""
    task = paper_task("map-elites", sim_seconds=0.5 if SMOKE else 20.0,
                      warmup_seconds=0.25 if SMOKE else 2.0)
    sizes = {"init_size": 20, "batch_size": 20} if SMOKE else {"init_size": 100, "batch_size": 50}
    with qdmod.Optimizer("map-elites", task, seed=2, workers=1 if SMOKE else 2,
                         strategy_params=sizes) as opt:
        opt.run(100 if SMOKE else 600).save(run_dir)


def main(out: Path, run_dir: Path | None) -> None:
    if run_dir is None:
        run_dir = out / "run"
        make_run(run_dir)
    run = load_run(run_dir)
    space = descriptor_space(run)  # rebuilt from the run's config.json

    members = population_ancestry(run.lineage, space)  # one row per final member
    means = members[["num_ancestors", "age", "ancestry_coverage_reachable",
                     "ancestry_qd_score"]].mean()
    print(f"{run.strategy}, {len(members)} members:", means.round(3).to_dict())

    k = int(run.metrics["evaluations"].iloc[-1])
    over_time = ancestry_over_time(run.lineage, space, [k // 4, k // 2, 3 * k // 4, k])
    out.mkdir(parents=True, exist_ok=True)
    over_time.to_csv(out / "ancestry_over_time.csv", index=False)

    best = members.loc[members["fitness"].idxmax()]
    graph = ancestry_graph(run, int(best["id"]))
    print(f"best: id {int(best['id'])}, fitness {best['fitness']:.4f}, "
          f"{int(best['num_ancestors'])} ancestors, {int(graph.edges['changed'].sum())} of "
          f"{len(graph.edges)} parent-child steps changed the body ({graph.basis})")
    png = save_figure(ancestry_tree(run, int(best["id"])), out, "ancestry", formats=("png",))
    run.close()
    print("ancestry tree ->", png[0])


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/examples/analysis"),
         Path(sys.argv[2]) if len(sys.argv) > 2 else None)
