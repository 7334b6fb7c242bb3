"""The study behind the MuJoCo settings: checks on evolved elites, cost, and PyBullet.

For each candidate :class:`~qdmod.robots.mujoco_physics.MujocoPhysics` of
:data:`CANDIDATES` (the same checks as the PyBullet study, :mod:`benchmarks.physics_study`):

* the audit (:func:`~benchmarks.exploits.exploit_table`) of random robots and of the
  best robots of MAP-Elites runs *evolved under that candidate* (from several seeds):
  still robots (< 1 cm in 40 s), module overlap (<= 5 mm), joint limits, the robustness
  verdicts (walks / chaotic / lucky start / numerics-sensitive / exploit), and the
  fitness at half the step (the audit's 1/480 s rung: within 10 % for 90 % of elites);
* ground penetration: the deepest contact with the ground of each robot held still
  (amplitudes 0) over 10 s after 2 s of settling, and while it walks (<= 2 mm);
* the cross-engine view: each robot's median fitness over the audit's starts in
  PyBullet (default physics), the ratio PyBullet / MuJoCo, and the Spearman rank
  correlation of the two over the candidate's robots;
* the cost: one 20 + 2 s evaluation of the same random 10-module / 5-servo robots in
  MuJoCo under the candidate and in PyBullet under its default, interleaved robot by
  robot, whole wall time (model build included).

Resumable: each candidate's table is ``OUT/audit-SLUG.csv`` and its costs
``OUT/cost-SLUG.csv``; a run again does only what is missing, and rebuilds
``OUT/study.csv`` and ``OUT/study.md``::

    python -m benchmarks.mujoco_study --out benchmarks/results/mujoco-study
"""

from __future__ import annotations

import argparse
import math
import re
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from benchmarks.exploits import exploit_table
from benchmarks.random_robots import ten_five
from qdmod.robots.audit import (
    CHECKS,
    FITNESS_FLOOR,
    VERDICTS,
    audit_starts,
    converged,
    ladder,
    still,
)
from qdmod.robots.encoding import from_json
from qdmod.robots.mujoco_physics import (
    DEFAULT_MUJOCO_PHYSICS,
    MUJOCO_SOLIMP,
    MUJOCO_SOLREF,
    MujocoPhysics,
)
from qdmod.robots.mujoco_world import MujocoRobot, MujocoWorld
from qdmod.robots.mujoco_world import simulate as simulate_mujoco
from qdmod.robots.physics import DEFAULT_PHYSICS
from qdmod.robots.simulation import World
from qdmod.robots.simulation import simulate as simulate_pybullet

#: Stiffer contacts than MuJoCo's defaults: a 0.01 s time constant (at least twice the
#: step, as MuJoCo requires) and an impedance of 0.95 to 0.99 (the study's choice).
_STIFF = replace(DEFAULT_MUJOCO_PHYSICS, solref=(0.01, 1.0),
                 solimp=(0.95, 0.99, 0.001, 0.5, 2.0))

#: The candidates, by label.
CANDIDATES: dict[str, MujocoPhysics] = {
    "probe: MuJoCo's contacts, kv 2": replace(DEFAULT_MUJOCO_PHYSICS,
                                              solref=MUJOCO_SOLREF, solimp=MUJOCO_SOLIMP),
    "stiff contacts": _STIFF,
    "stiff contacts, rolling friction 0.001 (condim 6)": replace(
        _STIFF, condim=6, rolling_friction=0.001),
    "stiff contacts, elliptic cone": replace(_STIFF, cone="elliptic"),
    "stiff contacts, servo kv 4": replace(_STIFF, servo_kv=4.0),
    "stiff contacts, 1/480 s": replace(_STIFF, timestep=1 / 480, solref=(0.005, 1.0)),
}
#: Ground penetration targets (m).
GROUND_TOLERANCE = 0.002
#: Fraction of elites whose fitness must agree at half the step.
HALF_STEP_TARGET = 0.9


def slug(label: str) -> str:
    """A candidate's label as a file-name part."""
    return re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-")


def ground_penetration(world: MujocoWorld, genome, settle: float = 2.0,
                       seconds: float = 10.0, walking: bool = False) -> float:
    """Deepest ground contact (m) of a robot held still (or walking) after ``settle`` s."""
    worst = [0.0]
    first = round(settle / world.timestep)

    def probe(robot: MujocoRobot, k: int) -> None:
        if k >= first and k % 8 == 0:
            worst[0] = max(worst[0], robot.terrain_penetration())

    simulate_mujoco(world, genome if walking else still(genome), seconds, settle,
                    on_step=probe)
    return worst[0]


def pybullet_medians(genomes: list, sim_seconds: float) -> list[float]:
    """Each robot's median fitness in PyBullet (default physics) over the audit's starts."""
    world = World("flat", physics=DEFAULT_PHYSICS)
    try:
        out = []
        for genome in genomes:
            values = [simulate_pybullet(world, genome, sim_seconds, 2.0, start=s).fitness
                      for s in audit_starts(genome)]
            out.append(float(np.median(values)) if np.isfinite(values).all() else math.nan)
        return out
    finally:
        world.close()


def candidate_table(physics: MujocoPhysics, robots: int, evaluations: int, top: int,
                    seed: int, runs: int, workers: int) -> pd.DataFrame:
    """The audit of one candidate with ground penetration and the PyBullet medians."""
    table = exploit_table(physics, robots, evaluations, 20.0, top, seed, runs,
                          workers=workers)
    world = MujocoWorld("flat", physics=physics)
    genomes = [from_json(g) for g in table["genome"]]
    table["ground_still_mm"] = [1e3 * ground_penetration(world, g) for g in genomes]
    table["ground_walking_mm"] = [1e3 * ground_penetration(world, g, seconds=20.0,
                                                           walking=True) for g in genomes]
    table["pybullet_median"] = pybullet_medians(genomes, 20.0)
    table["engine_ratio"] = table["pybullet_median"] / table["median_fitness"]
    half = ladder(physics)[1][0]
    table["half_step_fitness"] = table[f"ladder {half}"]
    table["half_step_agrees"] = [converged(h, m) for h, m in
                                 zip(table["half_step_fitness"], table["median_fitness"],
                                     strict=True)]
    return table


def cost_table(physics: MujocoPhysics, robots: int, seed: int = 0) -> pd.DataFrame:
    """Wall time of one 20 + 2 s evaluation per robot in each engine, interleaved."""
    rng = np.random.default_rng([seed, 10, 5])
    genomes = [ten_five(rng) for _ in range(robots)]
    mujoco, bullet = MujocoWorld("flat", physics=physics), World("flat")
    rows = []
    try:
        for i, genome in enumerate(genomes):
            start = time.perf_counter()
            mj = simulate_mujoco(mujoco, genome, 20.0, 2.0)
            mj_s = time.perf_counter() - start
            start = time.perf_counter()
            pb = simulate_pybullet(bullet, genome, 20.0, 2.0)
            pb_s = time.perf_counter() - start
            rows.append({"robot": i, "mujoco_s": mj_s, "pybullet_s": pb_s,
                         "mujoco_us_per_step": 1e6 * mj_s / mj.info["steps"],
                         "pybullet_us_per_step": 1e6 * pb_s / pb.info["steps"],
                         "mujoco_fitness": mj.fitness, "pybullet_fitness": pb.fitness})
    finally:
        bullet.close()
    return pd.DataFrame(rows)


def _count(mask: pd.Series) -> str:
    return f"{int(mask.sum())}/{len(mask)}"


def summary_row(label: str, physics: MujocoPhysics, table: pd.DataFrame,
                cost: pd.DataFrame) -> dict:
    """One candidate's row of the study."""
    row: dict = {"label": label, "default": physics == DEFAULT_MUJOCO_PHYSICS,
                 **{k: str(v) for k, v in physics.config().items()}}
    row["mujoco_us_per_step"] = float(cost["mujoco_us_per_step"].median())
    row["pybullet_us_per_step"] = float(cost["pybullet_us_per_step"].median())
    row["speedup"] = float((cost["pybullet_s"] / cost["mujoco_s"]).median())
    for source, group in table.groupby("source", sort=False):
        for check in CHECKS:
            row[f"{source}_{check}"] = _count(group[f"{check}_ok"].astype(bool))
        row[f"{source}_ground_still_mm"] = float(group["ground_still_mm"].max())
        row[f"{source}_ground_walking_mm"] = float(group["ground_walking_mm"].max())
        row[f"{source}_half_step"] = _count(group["half_step_agrees"].astype(bool))
        for verdict in VERDICTS:
            row[f"{source}_{verdict}"] = int((group["verdict"] == verdict).sum())
        moving = group[(group["median_fitness"].abs() > FITNESS_FLOOR)
                       | (group["pybullet_median"].abs() > FITNESS_FLOOR)]
        rho = (spearmanr(moving["median_fitness"], moving["pybullet_median"],
                         nan_policy="omit").statistic if len(moving) > 2 else math.nan)
        row[f"{source}_spearman"] = float(rho)
        ratio = group["engine_ratio"][group["median_fitness"] > FITNESS_FLOOR]
        row[f"{source}_ratio_median"] = float(ratio.median()) if len(ratio) else math.nan
        row[f"{source}_best"] = float(group["median_fitness"].max())
    elites = table[table["source"] == "elite"]
    row["elites_half_step_share"] = float(elites["half_step_agrees"].mean())
    return row


def study_markdown(study: pd.DataFrame) -> str:
    """The study as markdown: one row per candidate."""
    lines = [
        "| candidate | µs/step MuJoCo | µs/step PyBullet | speed-up per evaluation | "
        "elites: still, overlap, limits | elites within 10 % at half the step | "
        "deepest ground contact, still / walking (mm) | elite verdicts: exploit, chaotic, "
        "lucky start, numerics-sensitive, walks | Spearman with PyBullet (elites) | "
        "PyBullet / MuJoCo fitness (elites, median) | best elite median (m) |",
        "|" + "---|" * 11,
    ]
    for r in study.to_dict("records"):
        label = f"**{r['label']}** (default)" if r["default"] else r["label"]
        checks = ", ".join(str(r.get(f"elite_{c}", "")) for c in CHECKS)
        verdicts = ", ".join(str(r.get(f"elite_{v}", "")) for v in VERDICTS)
        ground = (f"{max(r['elite_ground_still_mm'], r['random_ground_still_mm']):.2f} / "
                  f"{max(r['elite_ground_walking_mm'], r['random_ground_walking_mm']):.2f}")
        lines.append(
            f"| {label} | {r['mujoco_us_per_step']:.1f} | {r['pybullet_us_per_step']:.1f} | "
            f"{r['speedup']:.1f}x | {checks} | {r['elite_half_step']} | {ground} | "
            f"{verdicts} | {r['elite_spearman']:.2f} | {r['elite_ratio_median']:.2f} | "
            f"{r['elite_best']:.3f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--candidates", nargs="+", default=list(CANDIDATES),
                        choices=list(CANDIDATES), metavar="LABEL")
    parser.add_argument("--robots", type=int, default=12, help="random robots audited")
    parser.add_argument("--evaluations", type=int, default=800)
    parser.add_argument("--top", type=int, default=10)
    parser.add_argument("--runs", type=int, default=2, help="MAP-Elites runs (seeds)")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--cost-robots", type=int, default=5)
    parser.add_argument("--summary-only", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for label in args.candidates:
        physics = CANDIDATES[label]
        audit_file = args.out / f"audit-{slug(label)}.csv"
        cost_file = args.out / f"cost-{slug(label)}.csv"
        if not audit_file.is_file():
            if args.summary_only:
                continue
            started = time.perf_counter()
            table = candidate_table(physics, args.robots, args.evaluations, args.top,
                                    args.seed, args.runs, args.workers)
            table.to_csv(audit_file, index=False)
            print(f"{label}: audited {len(table)} robots in "
                  f"{time.perf_counter() - started:.0f} s -> {audit_file}", flush=True)
        if not cost_file.is_file():
            if args.summary_only:
                continue
            cost_table(physics, args.cost_robots).to_csv(cost_file, index=False)
        rows.append(summary_row(label, physics, pd.read_csv(audit_file),
                                pd.read_csv(cost_file)))
    if not rows:
        print("no candidate finished yet")
        return
    study = pd.DataFrame(rows)
    study.to_csv(args.out / "study.csv", index=False)
    (args.out / "study.md").write_text(study_markdown(study))
    print(study_markdown(study))


if __name__ == "__main__":
    main()
