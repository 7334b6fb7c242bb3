"""Checks that a robot's fitness is locomotion, not a simulator artefact.

Evolution selects exactly the robots for which the simulator is wrong, so a run's best
robots are worth checking before their fitness is believed. :func:`audit_robot` replays
one robot and runs four checks, each with a tolerance:

* **still**: with every controller amplitude set to 0 (the joints hold their offsets)
  the root moves by at most :data:`STILL_TOLERANCE` in :data:`STILL_SECONDS`, measured
  once the robot has settled (after :data:`STILL_SETTLE_SECONDS`: moving its joints to
  their offsets may tip a robot over, which is real motion). A robot
  that glides with its joints still is pushed by unconverged contacts.
* **interpenetration**: no two modules overlap by more than
  :data:`PENETRATION_TOLERANCE` at any checked step (every :data:`CHECK_EVERY` steps),
  computed from the link poses and the modules' boxes, whatever the simulator's
  collision filter says. Pairs in contact by construction are not checked: a module
  with its own parent module (which includes a servo's two halves, see
  :mod:`qdmod.robots.collision`).
* **joint limits**: no joint goes past the +-1.57 rad limit by more than
  :data:`JOINT_TOLERANCE`.
* **converged**: the fitness is within :data:`FITNESS_TOLERANCE` (relative) or
  :data:`FITNESS_FLOOR` (absolute) of the fitness under :meth:`Physics.strict`
  settings (twice the iterations, half the step). Many evolved robots are chaotic: moving
  the start by a tenth of a millimetre changes their fitness by more than any solver
  setting does, and evolution keeps the lucky start. So both fitnesses are medians over
  the :data:`STARTS` (the recorded start and four starts 0.1 mm away); the spread of
  the five under the audited settings is reported as the robot's *sensitivity*.

A robot passes when all four pass; an unstable replay fails the checks it stops.
Beside them, :attr:`RobotAudit.reproducible` says whether the fitness from the recorded
start is within the same tolerance of the median over the starts: a robot that is not
had a lucky start, and its recorded fitness says little about how far it walks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.robots.geometry import Realisation, realise
from qdmod.robots.modules import JOINT_LIMIT
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.physics import Physics
from qdmod.robots.separation import separation
from qdmod.robots.simulation import STATUS_OK, Robot, SimulationResult, World, simulate
from qdmod.robots.terrains import make_terrain

#: Largest root displacement (m) of a robot with all amplitudes 0 over
#: :data:`STILL_SECONDS` once it has settled.
STILL_TOLERANCE = 0.01
#: Measured time (s) of the still check, whatever the evaluation's own duration.
STILL_SECONDS = 20.0
#: Settling time (s) before the still check measures: a robot whose joints move to
#: their offsets may tip over and rock for a few seconds, which is real motion.
STILL_SETTLE_SECONDS = 10.0
#: Largest interpenetration (m) of two modules not in contact by construction.
PENETRATION_TOLERANCE = 0.005
#: Largest excess (rad) of a joint angle over the joint limit.
JOINT_TOLERANCE = 0.02
#: Fitness agreement with the strict reference: relative, or absolute (m) if larger.
FITNESS_TOLERANCE = 0.10
FITNESS_FLOOR = 0.02
#: Start offsets (m) of the converged check: the recorded start, then 0.1 mm along +-x
#: and +-y.
STARTS = ((0.0, 0.0), (1e-4, 0.0), (-1e-4, 0.0), (0.0, 1e-4), (0.0, -1e-4))
#: Physics steps between two interpenetration checks (8: 30 checks per second).
CHECK_EVERY = 8

#: The checks, in table order.
CHECKS = ("still", "interpenetration", "joint_limits", "converged")


def still(morphology: Morphology) -> Morphology:
    """A copy of ``morphology`` whose controllers have amplitude 0 (offsets kept)."""

    def copy(module: Module) -> Module:
        controller = module.controller
        if controller is not None:
            controller = replace(controller, amplitude=0.0)
        return Module(module.kind, module.rotation, controller,
                      {face: copy(child) for face, child in module.children.items()})

    return Morphology(copy(morphology.root))


def _quaternions_to_matrices(q: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` rotation matrices of ``(n, 4)`` quaternions ``(x, y, z, w)``."""
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


class PenetrationProbe:
    """Interpenetration of a robot's modules from its link poses.

    Only pairs that can move relative to each other are checked (boxes of one rigid
    group keep the realisation's separation), and never a module with its parent.

    Parameters
    ----------
    realisation : Realisation

    Attributes
    ----------
    worst : float
        Deepest interpenetration seen so far (m, 0 if none).
    worst_pair : tuple of int or None
        Module indices of that pair.
    """

    def __init__(self, realisation: Realisation) -> None:
        groups = realisation.links
        boxes, group_of = [], []
        for link in groups:
            inv = link.frame.inverse()
            for box in link.boxes:
                boxes.append((inv.compose(box.frame), box))
                group_of.append(link.index)
        parent = {m.index: m.parent for m in realisation.modules}
        module = np.array([b.module for _, b in boxes], dtype=int)
        group = np.array(group_of, dtype=int)
        i, j = np.triu_indices(len(boxes), k=1)
        keep = ((group[i] != group[j]) & (module[i] != module[j])
                & np.array([parent[module[a]] != module[b] and parent[module[b]] != module[a]
                            for a, b in zip(i, j, strict=True)], dtype=bool))
        self._i, self._j = i[keep], j[keep]
        self._module = module
        self._group = group
        self._pos = np.array([f.position for f, _ in boxes]).reshape(-1, 3)
        self._rot = np.array([f.rotation for f, _ in boxes]).reshape(-1, 3, 3)
        self._half = np.array([b.half_extents for _, b in boxes]).reshape(-1, 3)
        self.worst = 0.0
        self.worst_pair: tuple[int, int] | None = None

    @property
    def pairs(self) -> int:
        """Number of box pairs checked."""
        return len(self._i)

    def measure(self, link_poses: np.ndarray) -> float:
        """Deepest interpenetration (m) at the given ``(n_groups, 7)`` link poses."""
        if not len(self._i):
            return 0.0
        rot_g = _quaternions_to_matrices(link_poses[:, 3:])[self._group]
        centres = np.einsum("nij,nj->ni", rot_g, self._pos) + link_poses[self._group, :3]
        rotations = rot_g @ self._rot
        i, j = self._i, self._j
        gap = separation(centres[i], rotations[i], self._half[i],
                         centres[j], rotations[j], self._half[j])
        k = int(np.argmin(gap))
        depth = max(0.0, -float(gap[k]))
        if depth > self.worst:
            self.worst = depth
            self.worst_pair = (int(self._module[i[k]]), int(self._module[j[k]]))
        return depth

    def __call__(self, robot: Robot, k: int) -> None:
        """An ``on_step`` hook of :func:`~qdmod.robots.simulation.simulate`."""
        if k % CHECK_EVERY == 0:
            self.measure(robot.link_poses())


class JointProbe:
    """The largest joint-limit excess (rad) and joint speed (rad/s) over the steps."""

    def __init__(self) -> None:
        self.excess = 0.0
        self.speed = 0.0

    def __call__(self, robot: Robot, k: int) -> None:
        """An ``on_step`` hook: reads every joint's state before step ``k``."""
        if robot.joints:
            q, v = robot.joint_positions(), robot.joint_velocities()
            self.excess = max(self.excess, float(np.max(np.abs(q))) - JOINT_LIMIT)
            self.speed = max(self.speed, float(np.max(np.abs(v))))


@dataclass
class RobotAudit:
    """The checks of one robot.

    Attributes
    ----------
    fitness, still_fitness : float
        Fitness under the audited settings from the recorded start, and of the still
        copy (NaN where the replay was unstable).
    median_fitness, strict_fitness : float
        Median fitness over :data:`STARTS` under the audited settings and under the
        strict reference.
    sensitivity : float
        Largest minus smallest fitness over :data:`STARTS` under the audited settings.
    penetration : float
        Deepest interpenetration of two checked modules (m).
    penetration_modules : tuple of int or None
        Realised module indices of that pair.
    joint_excess : float
        Largest joint angle beyond the limit (rad; negative if never reached).
    joint_speed : float
        Fastest joint speed (rad/s), for information.
    status : str
        Status of the replay under the audited settings.
    errors : list of str
        Why replays were unstable.
    passed : dict of str to bool
        One verdict per check of :data:`CHECKS`.
    """

    fitness: float
    still_fitness: float
    median_fitness: float
    strict_fitness: float
    sensitivity: float
    penetration: float
    penetration_modules: tuple[int, int] | None
    joint_excess: float
    joint_speed: float
    status: str
    errors: list[str] = field(default_factory=list)
    passed: dict[str, bool] = field(default_factory=dict)

    @property
    def trusted(self) -> bool:
        """Whether every check passed."""
        return all(self.passed.get(check, False) for check in CHECKS)

    @property
    def reproducible(self) -> bool:
        """Whether the fitness from the recorded start is within the tolerance of the median.

        The median is over :data:`STARTS`: a pass means the recorded start is not a lucky
        start of a chaotic robot. True when there is no fitness to compare (an unstable
        replay).
        """
        if not (math.isfinite(self.fitness) and math.isfinite(self.median_fitness)):
            return True
        return converged(self.fitness, self.median_fitness)

    @property
    def failed(self) -> list[str]:
        """The checks that failed."""
        return [check for check in CHECKS if not self.passed.get(check, False)]

    def row(self) -> dict[str, Any]:
        """A flat dict for a table."""
        return {
            "fitness": self.fitness, "still_fitness": self.still_fitness,
            "median_fitness": self.median_fitness, "strict_fitness": self.strict_fitness,
            "sensitivity": self.sensitivity, "penetration_mm": 1e3 * self.penetration,
            "joint_excess_rad": self.joint_excess, "joint_speed": self.joint_speed,
            "status": self.status, **{f"{c}_ok": self.passed.get(c, False) for c in CHECKS},
            "reproducible": self.reproducible,
            "verdict": self.verdict,
        }

    @property
    def verdict(self) -> str:
        """"trusted", or "rejected: " and the failed checks (and why a replay was unstable)."""
        if self.trusted:
            return "trusted"
        text = "rejected: " + ", ".join(self.failed)
        if self.status != STATUS_OK:
            text += f" (replay {self.status}: {self.errors[0] if self.errors else '?'})"
        return text


def converged(fitness: float, reference: float) -> bool:
    """Whether ``fitness`` agrees with ``reference`` within the tolerance."""
    if not (math.isfinite(fitness) and math.isfinite(reference)):
        return False
    return abs(fitness - reference) <= max(FITNESS_TOLERANCE * abs(reference), FITNESS_FLOOR)


def from_starts(world: World, morphology: Morphology | Realisation, sim_seconds: float,
                warmup_seconds: float, starts: Sequence[tuple[float, float]] = STARTS
                ) -> list[SimulationResult]:
    """One evaluation per start offset of :data:`STARTS` (or ``starts``)."""
    return [simulate(world, morphology, sim_seconds, warmup_seconds, shift=shift)
            for shift in starts]


def median_fitness(results: Sequence[SimulationResult]) -> float:
    """Median fitness of evaluations (NaN if any is unstable)."""
    fitness = np.array([r.fitness for r in results])
    return float(np.median(fitness)) if np.isfinite(fitness).all() else math.nan


def audit_robot(morphology: Morphology, physics: Physics, terrain: str = "flat",
                sim_seconds: float = 20.0, warmup_seconds: float = 2.0,
                terrain_params: dict[str, float] | None = None,
                worlds: dict[Physics, World] | None = None) -> RobotAudit:
    """Replays one robot and runs the checks.

    The robot is replayed as is, still, and from the :data:`STARTS` under the audited and
    the strict settings.

    Parameters
    ----------
    morphology : Morphology
        The robot.
    physics : Physics
        The settings to audit (a run's own).
    terrain, sim_seconds, warmup_seconds, terrain_params
        The evaluation, as in :class:`~qdmod.robots.locomotion.Locomotion`.
    worlds : dict, optional
        Worlds to reuse by physics (filled in as needed); closed by the caller.

    Returns
    -------
    RobotAudit
    """
    own = worlds is None
    worlds = {} if worlds is None else worlds

    def world(settings: Physics) -> World:
        if settings not in worlds:
            worlds[settings] = World(make_terrain(terrain, **(terrain_params or {})),
                                     physics=settings)
        return worlds[settings]

    try:
        realisation = realise(morphology)
        penetration, joints = PenetrationProbe(realisation), JointProbe()

        def probes(robot: Robot, k: int) -> None:
            penetration(robot, k)
            joints(robot, k)

        plain = simulate(world(physics), realisation, sim_seconds, warmup_seconds,
                         on_step=probes)
        quiet = simulate(world(physics), still(morphology), STILL_SECONDS,
                         STILL_SETTLE_SECONDS)
        moved = from_starts(world(physics), realisation, sim_seconds, warmup_seconds,
                            STARTS[1:])
        strict = from_starts(world(physics.strict()), realisation, sim_seconds,
                             warmup_seconds)
    finally:
        if own:
            for w in worlds.values():
                w.close()
    runs = [("replay", plain), ("still", quiet), *(("moved start", r) for r in moved),
            *(("strict", r) for r in strict)]
    errors = [f"{label}: {r.error}" for label, r in runs if r.error]
    starts = np.array([plain.fitness, *(r.fitness for r in moved)])
    median, strict_median = median_fitness([plain, *moved]), median_fitness(strict)
    sensitivity = float(starts.max() - starts.min()) if np.isfinite(starts).all() else math.nan
    passed = {
        "still": quiet.status == STATUS_OK and quiet.fitness <= STILL_TOLERANCE,
        "interpenetration": plain.status == STATUS_OK
        and penetration.worst <= PENETRATION_TOLERANCE,
        "joint_limits": plain.status == STATUS_OK and joints.excess <= JOINT_TOLERANCE,
        "converged": converged(median, strict_median),
    }
    return RobotAudit(plain.fitness, quiet.fitness, median, strict_median, sensitivity,
                      penetration.worst, penetration.worst_pair, joints.excess, joints.speed,
                      plain.status, errors, passed)




def run_robots(run_dir: str | Path, top: int = 10, ids: Sequence[int] | None = None
               ) -> tuple[dict[str, Any], pd.DataFrame]:
    """A robot run's best robots: its task config and a table of ``top`` (or ``ids``).

    The genomes come from ``population_genomes.jsonl`` (row ``i`` is population row
    ``i``) or, for individuals not in the final population, from the lineage.

    Returns
    -------
    tuple
        ``(task config, DataFrame)`` with columns ``id``, ``fitness`` (recorded) and
        ``genome`` (JSON text), best first.

    Raises
    ------
    ValueError
        Not a robot run, or no genomes for the asked individuals.
    """
    from qdmod.analysis.runs import load_run

    run = load_run(run_dir)
    try:
        task = dict(run.config.get("task") or {})
        if task.get("name") != "locomotion":
            raise ValueError(f"{run.path} is a run of task {task.get('name')!r}, not of the "
                             "robot task 'locomotion'")
        population = run.population
        if population is None or "fitness" not in population:
            raise ValueError(f"{run.path} has no population.csv with fitness values")
        table = population[["id", "fitness"]].copy()
        genomes_file = run.path / "population_genomes.jsonl"
        if genomes_file.is_file():
            lines = genomes_file.read_text().splitlines()
            if len(lines) != len(table):
                raise ValueError(f"{genomes_file} has {len(lines)} genomes for "
                                 f"{len(table)} population rows")
            table["genome"] = lines
        else:
            table["genome"] = None
        if ids is not None:
            known = set(table["id"])
            extra = [i for i in ids if i not in known]
            if extra and run.lineage is None:
                raise ValueError(f"individuals {extra} are not in the final population of "
                                 f"{run.path}, and it has no lineage to take them from")
            rows = []
            for ident in ids:
                if ident in known:
                    rows.append(table[table["id"] == ident].iloc[0].to_dict())
                    continue
                assert run.lineage is not None  # else the extra ids raised above
                try:
                    record = run.lineage.individual(ident, genomes=True)
                except KeyError:
                    raise ValueError(f"no individual {ident} in {run.path}") from None
                rows.append({"id": ident, "fitness": record.get("fitness"),
                             "genome": record.get("genome")})
            table = pd.DataFrame(rows, columns=["id", "fitness", "genome"])
        else:
            table = table[np.isfinite(table["fitness"].to_numpy(dtype=float))]
            table = table.sort_values("fitness", ascending=False, kind="stable").head(top)
        missing = table["genome"].isna()
        if missing.any():
            if run.lineage is None:
                raise ValueError(f"{run.path} holds no genomes (no population_genomes.jsonl "
                                 "and no lineage)")
            table.loc[missing, "genome"] = [run.lineage.individual(int(i), genomes=True)
                                            ["genome"] for i in table.loc[missing, "id"]]
        return task, table.reset_index(drop=True)
    finally:
        run.close()


def audit_run(run_dir: str | Path, top: int = 10, ids: Sequence[int] | None = None,
              on_robot: Callable[[dict[str, Any]], None] | None = None) -> pd.DataFrame:
    """Audits a robot run's best robots under the physics settings the run used.

    Parameters
    ----------
    run_dir : str or Path
        A run directory of the locomotion task (any qdmod version: a config without
        physics settings means :data:`~qdmod.robots.physics.LEGACY_PHYSICS`).
    top : int
        How many of the final population's best robots.
    ids : sequence of int, optional
        Audit these individuals instead.
    on_robot : callable, optional
        Called with each row as soon as it is done.

    Returns
    -------
    pandas.DataFrame
        One row per robot: ``id``, ``recorded`` fitness, then :meth:`RobotAudit.row`.
    """
    from qdmod.robots.encoding import from_json
    from qdmod.robots.physics import physics_of_task

    task, table = run_robots(run_dir, top, ids)
    physics = physics_of_task(task)
    rows = []
    worlds: dict[Physics, World] = {}
    try:
        for ident, recorded, genome in table[["id", "fitness", "genome"]].itertuples(
                index=False):
            audit = audit_robot(from_json(genome), physics, task.get("terrain", "flat"),
                                task.get("sim_seconds", 20.0), task.get("warmup_seconds", 2.0),
                                task.get("terrain_params") or None, worlds=worlds)
            row = {"id": int(ident), "recorded": float(recorded), **audit.row()}
            rows.append(row)
            if on_robot is not None:
                on_robot(row)
    finally:
        for world in worlds.values():
            world.close()
    return pd.DataFrame(rows)
