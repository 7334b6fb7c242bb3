"""Verdicts on a robot's fitness: it walks, or its fitness is luck or an artefact.

Evolution selects exactly the robots for which the simulator is wrong, and, since a
recorded fitness is one sample of a sensitive process, the robots whose sample was
lucky. :func:`audit_robot` replays a robot many ways and gives one of five verdicts
(:data:`VERDICTS`), the first that applies in this order:

* **exploit**: the fitness is not locomotion. With every controller amplitude set to 0
  (the joints hold their offsets) the root moves more than :data:`STILL_TOLERANCE` in
  :data:`STILL_SECONDS` once settled (after :data:`STILL_SETTLE_SECONDS`); or two
  modules not in contact by construction overlap by more than
  :data:`PENETRATION_TOLERANCE` (computed from the link poses and the modules' boxes,
  whatever the simulator's collision filter says); or a joint goes past the +-1.57 rad
  limit by more than :data:`JOINT_TOLERANCE`; or a replay is unstable; or the fitness
  falls at every rung of the :func:`ladder` of finer numerics and ends more than
  :data:`FITNESS_TOLERANCE` below the audited one.
* **chaotic**: over :data:`AUDIT_STARTS` starts moved by 1 mm (and turned by up to
  1 mrad; :mod:`qdmod.robots.starts`) the fitness spreads (largest minus smallest) by
  more than :data:`CHAOS_TOLERANCE` of its median (and more than :data:`FITNESS_FLOOR`):
  how far the robot walks is not a property of the robot.
* **lucky start**: the recorded fitness is not within :data:`FITNESS_TOLERANCE` (or
  :data:`FITNESS_FLOOR`) of the median over those starts: selection kept a lucky sample.
* **numerics-sensitive**: the median over those starts changes by more than
  :data:`FITNESS_TOLERANCE` (or :data:`FITNESS_FLOOR`) at some rung of the
  :func:`ladder` (1/360 s, 1/480 s, then :meth:`~qdmod.robots.physics.Physics.strict`),
  or a rung's replay is unstable: the fitness depends on the solver, not only on the
  robot. One strict replay is no reference (fitness jumps with the numerics rather than
  converging), so the ladder is read as a whole.
* **walks**: none of the above. Only a robot that walks is trusted.

Every number behind a verdict is in :meth:`RobotAudit.row`; ``docs/robot-benchmark.md``
shows one example robot of each class.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.checks import check_int
from qdmod.cores import usable_cores
from qdmod.evaluation.pool import new_pool
from qdmod.robots.audit_rules import AUDIT_HEADING_JITTER as AUDIT_HEADING_JITTER
from qdmod.robots.audit_rules import AUDIT_JITTER as AUDIT_JITTER
from qdmod.robots.audit_rules import AUDIT_STARTS as AUDIT_STARTS
from qdmod.robots.audit_rules import AUDIT_STREAM as AUDIT_STREAM
from qdmod.robots.audit_rules import CHAOS_TOLERANCE as CHAOS_TOLERANCE
from qdmod.robots.audit_rules import CHECK_EVERY as CHECK_EVERY
from qdmod.robots.audit_rules import CHECKS as CHECKS
from qdmod.robots.audit_rules import FITNESS_FLOOR as FITNESS_FLOOR
from qdmod.robots.audit_rules import FITNESS_TOLERANCE as FITNESS_TOLERANCE
from qdmod.robots.audit_rules import JOINT_TOLERANCE as JOINT_TOLERANCE
from qdmod.robots.audit_rules import PENETRATION_TOLERANCE as PENETRATION_TOLERANCE
from qdmod.robots.audit_rules import STILL_SECONDS as STILL_SECONDS
from qdmod.robots.audit_rules import STILL_SETTLE_SECONDS as STILL_SETTLE_SECONDS
from qdmod.robots.audit_rules import (  # re-exported: the audit's public numbers
    STILL_TOLERANCE as STILL_TOLERANCE,
)
from qdmod.robots.audit_rules import VERDICTS as VERDICTS
from qdmod.robots.engines import EngineSettings, make_world, realise_for, simulate_in
from qdmod.robots.geometry import Realisation
from qdmod.robots.modules import JOINT_LIMIT
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.separation import separation
from qdmod.robots.simulation import STATUS_OK, Robot, SimulationResult
from qdmod.robots.starts import NOMINAL, Start, jittered_starts
from qdmod.task import AUDITABLE
from qdmod.tasks import task_capabilities


def ladder(physics: EngineSettings) -> tuple[tuple[str, EngineSettings], ...]:
    """The finer numerics a fitness is checked along, coarsest first: (label, physics).

    A step 1.5 and 2 times finer with the same solver, then
    :meth:`~qdmod.robots.physics.Physics.strict` (a step 2 times finer with twice the
    iterations and a hundredth of the residual); error reductions per second kept.
    The same for MuJoCo's settings (:meth:`~qdmod.robots.mujoco_physics.MujocoPhysics.strict`).
    """
    def label(settings: EngineSettings) -> str:
        return f"1/{1 / settings.timestep:.0f} s, {settings.solver_iterations} it"

    rungs: tuple[EngineSettings, ...] = (physics.refined(1.5), physics.refined(2),
                                         physics.strict())
    return tuple((label(r), r) for r in rungs)


def audit_starts(morphology: Morphology) -> tuple[Start, ...]:
    """The :data:`AUDIT_STARTS` starts an audit replays ``morphology`` from."""
    return jittered_starts(morphology, AUDIT_STARTS, AUDIT_JITTER, AUDIT_HEADING_JITTER,
                           stream=AUDIT_STREAM)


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
        q = robot.joint_positions()
        if q.size:  # either engine's robot handle
            v = robot.joint_velocities()
            self.excess = max(self.excess, float(np.max(np.abs(q))) - JOINT_LIMIT)
            self.speed = max(self.speed, float(np.max(np.abs(v))))

@dataclass
class RobotAudit:
    """The replays of one robot and its verdict.

    Attributes
    ----------
    recorded : float
        The fitness the run recorded (NaN if not given: the nominal replay stands in).
    fitness, still_fitness : float
        Fitness from the nominal start under the audited settings, and of the still
        copy over :data:`STILL_SECONDS` (NaN where the replay was unstable).
    start_fitness : tuple of float
        Fitness from each of the :func:`audit_starts` under the audited settings.
    median_fitness : float
        Their median (NaN if any replay was unstable).
    spread : float
        Their largest minus smallest.
    ladder_fitness : dict of str to float
        The median over the same starts at each rung of :func:`ladder`, by label.
    penetration : float
        Deepest interpenetration of two checked modules (m).
    penetration_modules : tuple of int or None
        Realised module indices of that pair.
    joint_excess : float
        Largest joint angle beyond the limit (rad; negative if never reached).
    joint_speed : float
        Fastest joint speed (rad/s), for information.
    status : str
        Status of the nominal replay under the audited settings.
    errors : list of str
        Why replays were unstable.
    passed : dict of str to bool
        The physical checks of :data:`CHECKS`.
    """

    recorded: float
    fitness: float
    still_fitness: float
    start_fitness: tuple[float, ...]
    median_fitness: float
    spread: float
    ladder_fitness: dict[str, float]
    penetration: float
    penetration_modules: tuple[int, int] | None
    joint_excess: float
    joint_speed: float
    status: str
    errors: list[str] = field(default_factory=list)
    passed: dict[str, bool] = field(default_factory=dict)
    unstable_replays: int = 0

    @property
    def reference(self) -> float:
        """The fitness judged: the recorded one, or the nominal replay's if none."""
        return self.recorded if math.isfinite(self.recorded) else self.fitness

    @property
    def chaotic(self) -> bool:
        """Whether the fitness spreads over the starts by more than the tolerance."""
        if not math.isfinite(self.spread):
            return False
        return self.spread > max(CHAOS_TOLERANCE * abs(self.median_fitness), FITNESS_FLOOR)

    @property
    def lucky_start(self) -> bool:
        """Whether the recorded fitness is not within the tolerance of the median."""
        if not math.isfinite(self.median_fitness):
            return False
        return not converged(self.reference, self.median_fitness)

    @property
    def numerics_sensitive(self) -> bool:
        """Whether some rung of the ladder moves the median beyond the tolerance."""
        return any(not converged(value, self.median_fitness)
                   for value in self.ladder_fitness.values())

    @property
    def falls_with_numerics(self) -> bool:
        """Whether the median falls at every rung, ending below the tolerance."""
        values = [self.median_fitness, *self.ladder_fitness.values()]
        if not all(math.isfinite(v) for v in values):
            return False
        falling = all(b < a for a, b in itertools.pairwise(values))
        return falling and not converged(values[-1], values[0])

    @property
    def reasons(self) -> list[str]:
        """Why the robot is not trusted (empty when it walks), most serious first."""
        out = [f"{check} failed" for check in CHECKS if not self.passed.get(check, False)]
        if self.unstable_replays:
            out.append(f"{self.unstable_replays} replay(s) unstable")
        if self.falls_with_numerics:
            out.append("fitness falls as the numerics get finer")
        if out:
            return out
        if self.chaotic:
            out.append(f"spread {self.spread:.3f} m over starts 1 mm apart "
                       f"(median {self.median_fitness:.3f} m)")
        if self.lucky_start:
            out.append(f"recorded {self.reference:.3f} m, median over fresh starts "
                       f"{self.median_fitness:.3f} m")
        if self.numerics_sensitive:
            far = [f"{label}: {value:.3f} m" for label, value in self.ladder_fitness.items()
                   if not converged(value, self.median_fitness)]
            out.append("median " + ", ".join(far))
        return out

    @property
    def verdict(self) -> str:
        """One of :data:`VERDICTS`: the first that applies."""
        physical = (not all(self.passed.get(c, False) for c in CHECKS)
                    or self.unstable_replays > 0 or self.falls_with_numerics)
        if physical:
            return "exploit"
        if self.chaotic:
            return "chaotic"
        if self.lucky_start:
            return "lucky start"
        if self.numerics_sensitive:
            return "numerics-sensitive"
        return "walks"

    @property
    def trusted(self) -> bool:
        """Whether the verdict is "walks"."""
        return self.verdict == "walks"

    @property
    def failed(self) -> list[str]:
        """The physical checks that failed."""
        return [check for check in CHECKS if not self.passed.get(check, False)]

    def row(self) -> dict[str, Any]:
        """A flat dict for a table: every number, the flags, the verdict and why."""
        return {
            "fitness": self.fitness, "still_fitness": self.still_fitness,
            "median_fitness": self.median_fitness, "spread": self.spread,
            "start_fitness": " ".join(f"{v:.4f}" for v in self.start_fitness),
            **{f"ladder {label}": value for label, value in self.ladder_fitness.items()},
            "strict_fitness": list(self.ladder_fitness.values())[-1]
            if self.ladder_fitness else math.nan,
            "penetration_mm": 1e3 * self.penetration,
            "joint_excess_rad": self.joint_excess, "joint_speed": self.joint_speed,
            "status": self.status, **{f"{c}_ok": self.passed.get(c, False) for c in CHECKS},
            "chaotic": self.chaotic, "lucky_start": self.lucky_start,
            "numerics_sensitive": self.numerics_sensitive,
            "falls_with_numerics": self.falls_with_numerics,
            "verdict": self.verdict, "trusted": self.trusted,
            "why": "; ".join(self.reasons + self.errors[:1]),
        }


def converged(fitness: float, reference: float) -> bool:
    """Whether ``fitness`` agrees with ``reference`` within the tolerance."""
    if not (math.isfinite(fitness) and math.isfinite(reference)):
        return False
    return abs(fitness - reference) <= max(FITNESS_TOLERANCE * abs(reference), FITNESS_FLOOR)


def from_starts(world: Any, morphology: Morphology | Realisation, sim_seconds: float,
                warmup_seconds: float, starts: Sequence[Start]) -> list[SimulationResult]:
    """One evaluation per start, in a world of either engine."""
    return [simulate_in(world, morphology, sim_seconds, warmup_seconds, start=start)
            for start in starts]


def median_fitness(results: Sequence[SimulationResult]) -> float:
    """Median fitness of evaluations (NaN if any is unstable)."""
    fitness = np.array([r.fitness for r in results])
    return float(np.median(fitness)) if np.isfinite(fitness).all() else math.nan


def audit_robot(morphology: Morphology, physics: EngineSettings, terrain: str = "flat",
                sim_seconds: float = 20.0, warmup_seconds: float = 2.0,
                terrain_params: dict[str, float] | None = None,
                worlds: dict[Any, Any] | None = None,
                recorded: float = math.nan) -> RobotAudit:
    """Replays one robot every way the verdicts need and returns them.

    The robot is replayed from the nominal start with probes (overlap, joint limits),
    still, from the :func:`audit_starts` under the audited settings and at every rung
    of the :func:`ladder`: about 45 evaluations' worth of simulation.

    Parameters
    ----------
    morphology : Morphology
        The robot.
    physics : Physics or MujocoPhysics
        The settings to audit (a run's own, or the other engine's): the engine is
        theirs (:mod:`qdmod.robots.engines`).
    terrain, sim_seconds, warmup_seconds, terrain_params
        The evaluation, as in :class:`~qdmod.robots.locomotion.Locomotion`.
    worlds : dict, optional
        Worlds to reuse by physics (filled in as needed); closed by the caller.
    recorded : float
        The fitness the run recorded (NaN: judge the nominal replay's).

    Returns
    -------
    RobotAudit
    """
    own = worlds is None
    worlds = {} if worlds is None else worlds

    def world(settings: EngineSettings) -> Any:
        if settings not in worlds:
            worlds[settings] = make_world(settings, terrain, terrain_params)
        return worlds[settings]

    starts = audit_starts(morphology)
    try:
        realisation = realise_for(morphology, physics)
        penetration, joints = PenetrationProbe(realisation), JointProbe()

        def probes(robot: Robot, k: int) -> None:
            penetration(robot, k)
            joints(robot, k)

        plain = simulate_in(world(physics), realisation, sim_seconds, warmup_seconds,
                            on_step=probes, start=NOMINAL)
        quiet = simulate_in(world(physics), realise_for(still(morphology), physics),
                            STILL_SECONDS, STILL_SETTLE_SECONDS)
        moved = from_starts(world(physics), realisation, sim_seconds, warmup_seconds, starts)
        rungs = {label: from_starts(world(settings), realisation, sim_seconds,
                                    warmup_seconds, starts)
                 for label, settings in ladder(physics)}
    finally:
        if own:
            for w in worlds.values():
                w.close()
    runs = [("replay", plain), ("still", quiet), *(("moved start", r) for r in moved),
            *((label, r) for label, results in rungs.items() for r in results)]
    errors = [f"{label}: {r.error}" for label, r in runs if r.error]
    fitness = tuple(float(r.fitness) for r in moved)
    spread = float(max(fitness) - min(fitness)) if np.isfinite(fitness).all() else math.nan
    passed = {
        "still": quiet.status == STATUS_OK and quiet.fitness <= STILL_TOLERANCE,
        "interpenetration": plain.status == STATUS_OK
        and penetration.worst <= PENETRATION_TOLERANCE,
        "joint_limits": plain.status == STATUS_OK and joints.excess <= JOINT_TOLERANCE,
    }
    unstable = sum(r.status != STATUS_OK for _, r in runs[:2]) + sum(
        r.status != STATUS_OK for r in moved)
    return RobotAudit(float(recorded), plain.fitness, quiet.fitness, fitness,
                      median_fitness(moved), spread,
                      {label: median_fitness(results) for label, results in rungs.items()},
                      penetration.worst, penetration.worst_pair, joints.excess, joints.speed,
                      plain.status, errors, passed, unstable)


def run_robots(run_dir: str | Path, top: int = 10, ids: Sequence[int] | None = None,
               need: str = AUDITABLE) -> tuple[dict[str, Any], pd.DataFrame]:
    """A robot run's best robots: its task config and a table of ``top`` (or ``ids``).

    The genomes come from ``population_genomes.jsonl`` (row ``i`` is population row
    ``i``) or, for individuals not in the final population, from the lineage. ``need``
    is the capability the run's task must have (:attr:`qdmod.Task.capabilities`):
    :data:`~qdmod.task.AUDITABLE` by default (a fitness an audit can check); the
    best-robots figure asks :data:`~qdmod.task.REPLAYABLE`, to picture the surrogate's
    robots too.

    Returns
    -------
    tuple
        ``(task config, DataFrame)`` with columns ``id``, ``fitness`` (recorded) and
        ``genome`` (JSON text), best first.

    Raises
    ------
    ValueError
        Not a run of a task with the capability ``need``, or no genomes for the asked
        individuals.
    """
    from qdmod.analysis.runs import load_run

    run = load_run(run_dir)
    try:
        task = dict(run.config.get("task") or {})
        if need not in task_capabilities(task):
            raise ValueError(f"{run.path} is a run of task {task.get('name')!r}, which is "
                             f"not {need} (a robot task's runs are)")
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


#: Worlds of an audit worker process, by terrain and settings (kept between robots).
_WORKER_WORLDS: dict[tuple[str, str], dict[Any, Any]] = {}


def _audit_in_worker(genome: str, physics: EngineSettings, task: dict[str, Any],
                     recorded: float, other: EngineSettings | None = None
                     ) -> dict[str, Any]:
    """Audits one robot (its JSON) in a worker process; the row of :func:`audit_run`.

    With ``other`` settings (of the other engine) the robot is audited there too and
    the rows are joined (:func:`~qdmod.robots.cross_engine.cross_engine_row`).
    """
    import json

    from qdmod.robots.encoding import from_json

    terrain = task.get("terrain", "flat")
    params = task.get("terrain_params") or None
    morphology = from_json(genome)

    def audit(settings: EngineSettings, fitness: float) -> dict[str, Any]:
        key = (json.dumps([terrain, params], sort_keys=True), repr(settings))
        worlds = _WORKER_WORLDS.setdefault(key, {})
        return audit_robot(morphology, settings, terrain, task.get("sim_seconds", 20.0),
                           task.get("warmup_seconds", 2.0), params, worlds=worlds,
                           recorded=fitness).row()

    row = audit(physics, recorded)
    if other is None:
        return row
    from qdmod.robots.cross_engine import cross_engine_row
    from qdmod.robots.engines import engine_of_settings

    # the other engine has no recorded fitness: its nominal replay is its reference
    return cross_engine_row(row, audit(other, math.nan), engine_of_settings(other))


def audit_run(run_dir: str | Path, top: int = 10, ids: Sequence[int] | None = None,
              on_robot: Callable[[dict[str, Any]], None] | None = None,
              workers: int = 1, engine: str | None = None) -> pd.DataFrame:
    """Audits a robot run's best robots under the physics settings the run used.

    Parameters
    ----------
    run_dir : str or Path
        A run directory of the locomotion task, of either engine (any qdmod version: a
        config without physics settings means
        :data:`~qdmod.robots.physics.LEGACY_PHYSICS`).
    top : int
        How many of the final population's best robots.
    ids : sequence of int, optional
        Audit these individuals instead.
    on_robot : callable, optional
        Called with each row as soon as it is done, in table order.
    workers : int
        Robots audited at once, each in a process of its own (1: in this process).
    engine : str, optional
        None or the run's engine: audit there. ``"other"`` or the other engine's name:
        the cross-engine audit, each robot audited in the run's engine and in the other
        with that engine's default settings (:mod:`qdmod.robots.cross_engine`).

    Returns
    -------
    pandas.DataFrame
        One row per robot: ``id``, ``recorded`` fitness, then :meth:`RobotAudit.row`
        (and the cross-engine columns of
        :func:`~qdmod.robots.cross_engine.cross_engine_row`).
    """
    from qdmod.robots.engines import (
        check_engine,
        default_settings,
        engine_of_settings,
        other_engine,
        settings_of_task,
    )

    workers = check_int("workers", workers, 1)
    task, table = run_robots(run_dir, top, ids)
    physics = settings_of_task(task)
    own = engine_of_settings(physics)
    other = None
    if engine is not None:
        name = other_engine(own) if engine == "other" else check_engine(engine)
        if name != own:
            other = default_settings(name)
    jobs = [(int(i), float(r), str(g))
            for i, r, g in table[["id", "fitness", "genome"]].itertuples(index=False)]
    rows = []

    def done(ident: int, recorded: float, row: dict[str, Any]) -> None:
        full = {"id": ident, "recorded": recorded, **row}
        rows.append(full)
        if on_robot is not None:
            on_robot(full)

    if workers == 1 or len(jobs) <= 1:
        try:
            for ident, recorded, genome in jobs:
                done(ident, recorded,
                     _audit_in_worker(genome, physics, task, recorded, other))
        finally:
            for worlds in _WORKER_WORLDS.values():
                for world in worlds.values():
                    world.close()
            _WORKER_WORLDS.clear()
    else:
        with new_pool(min(workers, len(jobs), usable_cores())) as pool:
            futures = [pool.submit(_audit_in_worker, g, physics, task, r, other)
                       for _, r, g in jobs]
            for (ident, recorded, _), future in zip(jobs, futures, strict=True):
                done(ident, recorded, future.result())
    return pd.DataFrame(rows)
