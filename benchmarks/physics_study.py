"""The study behind the default physics settings: cost and exploit checks per candidate.

For each candidate :class:`~qdmod.robots.physics.Physics`:

* its cost: microseconds inside ``stepSimulation`` per 1/240 s of simulated time, on
  random robots that realise 10 modules with 5 servos, 20 + 2 s on flat ground, the
  candidates timed in turn on each robot (so a noisy neighbour slows them alike);
* its exploit checks (:mod:`benchmarks.exploits`): random robots, and the best
  robots of a MAP-Elites run *evolved under that candidate*, since evolution finds
  exactly the robots a setting gets wrong.

Usage::

    python -m benchmarks.physics_study [--candidates "100 it" "200 it" ...]
        [--robots 12] [--evaluations 800] [--sim-seconds 8] [--top 10] [--seed 11]
        [--runs 1] [--cost-robots 10] [--out DIR]

It prints the table that ``docs/robot-benchmark.md`` quotes. It writes ``DIR/study.csv``
and ``DIR/study.md`` (one row per candidate of :data:`CANDIDATES`) and
``DIR/audit-LABEL.csv`` (one row per audited robot) when ``--out`` is given; hours at
the default sizes on 2 cores. ``--summarise DIR`` rebuilds the study table from the
audits and ``costs.csv`` saved in DIR. ``--plans`` instead times the collision plans of
:data:`PLANS` (pruned pairs and merged pieces against none) under the default physics,
and ``--costs`` only the candidates' cost.
"""

from __future__ import annotations

import argparse
import re
import statistics
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.exploits import exploit_table
from benchmarks.random_robots import ten_five
from benchmarks.robot_eval import timed_simulate
from qdmod.robots.audit import CHECKS
from qdmod.robots.collision import LEGACY_LINKS, MODULE_PAIRS
from qdmod.robots.physics import DEFAULT_PHYSICS, LEGACY_PHYSICS, TIMESTEP, Physics
from qdmod.robots.simulation import World


def candidate(iterations: int, cone: bool = False, anchors: bool = False,
              timestep: float = TIMESTEP) -> Physics:
    """A candidate of the study: qdmod's physics with these solver and friction settings.

    Every setting is given, whatever the defaults are.
    """
    return Physics(timestep=timestep, solver_iterations=iterations, cone_friction=cone,
                   friction_anchors=anchors)


#: The candidates of the study, by label.
CANDIDATES: dict[str, Physics] = {
    "qdmod 0.1: 20 it, parent links excluded": LEGACY_PHYSICS,
    "20 it": candidate(20),
    "50 it, cone (the original framework's solver)": candidate(50, cone=True),
    "100 it": candidate(100),
    "200 it": candidate(200),
    "100 it, anchors": candidate(100, anchors=True),
    "200 it, anchors": candidate(200, anchors=True),
    "100 it, cone, anchors": candidate(100, cone=True, anchors=True),
    "200 it, cone, anchors": candidate(200, cone=True, anchors=True),
    "100 it, anchors, 1/480 s": candidate(100, anchors=True, timestep=1 / 480),
}


def step_costs(candidates: Mapping[str, Physics], robots: int = 10,
               sim_seconds: float = 20.0, seed: int = 0) -> pd.DataFrame:
    """Physics cost per candidate on 10-module / 5-servo robots, candidates interleaved.

    Parameters
    ----------
    candidates : mapping of str to Physics
    robots : int
        Random robots realising 10 modules with 5 servos.
    sim_seconds : float
        Measured time of each evaluation (s), after a 2 s warm-up.
    seed : int

    Returns
    -------
    pandas.DataFrame
        One row per candidate: ``label``, ``us_per_step`` (median over robots of the
        time inside ``stepSimulation`` per 1/240 s simulated) and ``eval_s`` (median
        evaluation wall time).
    """
    rng = np.random.default_rng([seed, 4])
    bodies = [ten_five(rng) for _ in range(robots)]
    worlds = {label: World("flat", physics=physics) for label, physics in candidates.items()}
    per_step: dict[str, list[float]] = {label: [] for label in candidates}
    wall: dict[str, list[float]] = {label: [] for label in candidates}
    try:
        for body in bodies:
            for label, world in worlds.items():
                seconds, inside, _ = timed_simulate(world, body, sim_seconds)
                simulated_steps = (sim_seconds + 2.0) * 240
                per_step[label].append(inside / simulated_steps * 1e6)
                wall[label].append(seconds)
    finally:
        for world in worlds.values():
            world.close()
    return pd.DataFrame([{"label": label, "us_per_step": statistics.median(per_step[label]),
                          "eval_s": statistics.median(wall[label])} for label in candidates])


#: Collision plans compared by :func:`plan_costs`: label -> ``plan`` keyword arguments.
PLANS: dict[str, dict] = {
    "qdmod: pieces merged, pairs pruned": {},
    "pairs not pruned": {"prune": False},
    "one piece per box": {"merge": False},
    "one piece per box, pairs not pruned": {"prune": False, "merge": False},
    "qdmod 0.1: one link per rigid group, parent links excluded": {"mode": LEGACY_LINKS},
}


def _stepped_cost(world: World, morphology, layout, steps: int) -> float:
    """Seconds inside ``stepSimulation`` over ``steps`` steps of the robot built from ``layout``.

    The robot's controllers run during the steps.
    """
    import time

    from qdmod.optional import optional_import

    with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
        import pybullet as p

    from qdmod.robots.builder import build, forget_filters
    from qdmod.robots.controller import targets as wave_targets
    from qdmod.robots.geometry import realise

    realisation = realise(morphology)
    built = build(world.client, realisation, world.terrain.spawn_offset(), world.shapes,
                  layout=layout(realisation), friction_anchors=world.physics.friction_anchors,
                  position_gain=world.physics.position_gain)
    client, joints = world.client, list(built.joints)
    forces = [1.8] * len(joints)
    gains = [world.physics.position_gain] * len(joints)
    t = np.arange(steps, dtype=np.float64) * world.timestep
    targets = wave_targets(realisation.controllers, t[:, None]).tolist()
    inside = 0.0
    try:
        for k in range(steps):
            if joints:
                p.setJointMotorControlArray(built.body, joints, p.POSITION_CONTROL,
                                            targetPositions=targets[k], forces=forces,
                                            positionGains=gains, physicsClientId=client)
            start = time.perf_counter()
            p.stepSimulation(physicsClientId=client)
            inside += time.perf_counter() - start
    finally:
        p.removeBody(built.body, physicsClientId=client)
        forget_filters(client, built)
    return inside


def plan_costs(robots: int = 10, sim_seconds: float = 20.0, seed: int = 0,
               physics: Physics = DEFAULT_PHYSICS) -> pd.DataFrame:
    """Physics cost of the collision plans of :data:`PLANS`, interleaved per robot.

    Pruning and merging change no contact (pruned pairs never come within Bullet's
    contact distance; merged boxes are the same solid), only the work of a step.

    Returns
    -------
    pandas.DataFrame
        ``label``, ``pieces`` (mean PyBullet links per robot) and ``us_per_step``
        (median over robots, per 1/240 s simulated).
    """
    from qdmod.robots.collision import plan
    from qdmod.robots.geometry import realise

    rng = np.random.default_rng([seed, 4])
    bodies = [ten_five(rng) for _ in range(robots)]
    steps = round((sim_seconds + 2.0) / physics.timestep)
    costs: dict[str, list[float]] = {label: [] for label in PLANS}
    pieces: dict[str, list[int]] = {label: [] for label in PLANS}
    with World("flat", physics=physics) as world:
        for body in bodies:
            for label, options in PLANS.items():
                options = {"mode": MODULE_PAIRS, **options}

                def layout(realisation, options=options):
                    return plan(realisation, **options)

                pieces[label].append(len(layout(realise(body)).pieces))
                seconds = _stepped_cost(world, body, layout, steps)
                costs[label].append(seconds / ((sim_seconds + 2.0) * 240) * 1e6)
    return pd.DataFrame([{"label": label, "pieces": float(np.mean(pieces[label])),
                          "us_per_step": statistics.median(costs[label])} for label in PLANS])


def physics_study(candidates: Mapping[str, Physics] | None = None, robots: int = 12,
                  evaluations: int = 800, sim_seconds: float = 8.0, top: int = 10,
                  seed: int = 11, runs: int = 1, cost_robots: int = 10,
                  on_candidate: Callable[[str, pd.DataFrame], None] | None = None
                  ) -> pd.DataFrame:
    """Cost and exploit checks of every candidate (see the module docstring).

    ``on_candidate(label, audit table)`` is called as each candidate is done.

    Returns
    -------
    pandas.DataFrame
        One row per candidate: ``label``, the settings, ``us_per_step``, ``eval_s`` and,
        for random robots and elites, the robots passing each check and the worst
        still drift (mm).
    """
    candidates = dict(CANDIDATES if candidates is None else candidates)
    costs = (step_costs(candidates, cost_robots).set_index("label") if cost_robots
             else pd.DataFrame({"us_per_step": np.nan, "eval_s": np.nan}, index=list(candidates)))
    rows = []
    for label, physics in candidates.items():
        table = exploit_table(physics, robots, evaluations, sim_seconds, top, seed, runs)
        if on_candidate is not None:
            on_candidate(label, table)
        rows.append(candidate_row(label, physics, table, costs.loc[label].to_dict()))
    return pd.DataFrame(rows)


def candidate_row(label: str, physics: Physics, table: pd.DataFrame,
                  cost: Mapping[str, float] | None = None) -> dict:
    """One row of the study: the candidate's settings, cost and checks.

    Parameters
    ----------
    label : str
    physics : Physics
    table : pandas.DataFrame
        Its audits (:func:`~benchmarks.exploits.exploit_table`).
    cost : mapping, optional
        ``us_per_step`` and ``eval_s``.

    Returns
    -------
    dict
    """
    row = {"label": label, "default": physics == DEFAULT_PHYSICS, **physics.config(),
           "us_per_step": np.nan, "eval_s": np.nan, **(cost or {})}
    for source, group in table.groupby("source", sort=False):
        for check in CHECKS:
            row[f"{source}_{check}"] = f"{int(group[f'{check}_ok'].sum())}/{len(group)}"
        trusted = int(group["trusted"].astype(bool).sum())
        row[f"{source}_trusted"] = f"{trusted}/{len(group)}"
        steady = int((~group["numerics_sensitive"].astype(bool)).sum())
        row[f"{source}_numerics"] = f"{steady}/{len(group)}"
        row[f"{source}_worst_still_mm"] = 1e3 * group["still_fitness"].max()
        row[f"{source}_best_fitness"] = group["fitness"].max()
        row[f"{source}_lucky_starts"] = int(group["lucky_start"].astype(bool).sum())
    return row


def study_markdown(study: pd.DataFrame) -> str:
    """The study as a markdown table: one row per candidate, cost and checks passed.

    Parameters
    ----------
    study : pandas.DataFrame
        As returned by :func:`physics_study` (``us_per_step`` may be NaN).

    Returns
    -------
    str
    """
    header = ("| candidate | µs per 1/240 s | random robots: still, overlap, limits, steady "
              "along the ladder | evolved elites: still, overlap, limits, steady along the "
              "ladder | elites trusted "
              "| worst still drift of an elite | elites on a lucky start |")
    lines = [header, "|" + "---|" * 7]
    for row in study.itertuples(index=False):
        data = row._asdict()
        cost = "" if pd.isna(data["us_per_step"]) else f"{data['us_per_step']:.0f}"
        cells = {}
        for source in ("random", "elite"):
            cells[source] = ", ".join(str(data.get(f"{source}_{check}", ""))
                                      for check in (*CHECKS, "numerics"))
        label = f"**{data['label']}** (default)" if data["default"] else data["label"]
        lines.append(f"| {label} | {cost} | {cells['random']} | {cells['elite']} | "
                     f"{data.get('elite_trusted', '')} | "
                     f"{data.get('elite_worst_still_mm', float('nan')):.1f} mm | "
                     f"{data.get('elite_lucky_starts', '')} |")
    return "\n".join(lines) + "\n"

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
