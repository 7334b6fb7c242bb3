"""The simulated world, robot handles and the locomotion evaluation.

A :class:`World` owns one PyBullet DIRECT client (every call passes its client id, so
several Worlds in one process never disturb each other; no process-global Bullet
setting is changed) and builds its terrain once. Robots are added and removed; the
world is not rebuilt per evaluation, only every :data:`REBUILD_EVERY` robots, because
PyBullet frees a removed body's memory only on ``resetSimulation``
(:meth:`World.rebuild`). :func:`simulate` evaluates one morphology in a World.

Determinism
-----------
The same genome gives the same result bit for bit in any World on the same terrain,
whatever the World evaluated before, in this process or another:

* the terrain's collision objects are created first, so removing a robot restores the
  collision world's object list, broadphase pairs and contact manifolds to the
  terrain-only state (no static pair makes a manifold);
* ``deterministicOverlappingPairs`` makes Bullet process overlapping pairs sorted by
  broadphase proxy id, so the solver order depends only on the relative creation order
  of the robot's links and the terrain, never on hash-table history;
* collision shapes are cached by their (rounded) geometry and made from the rounded
  numbers, so a shape does not depend on which robot created it first;
* evaluations start from a fresh multibody with zero velocities and only ever read the
  state (pose, velocity and link queries do not change it);
* a rebuild resets the client and redoes exactly what a new World does.

Nothing is saved and restored: removing the robot is the whole reset (well under a
millisecond; building the next robot takes one to three). The tests check all this on
every terrain: a genome evaluated again after others, after rebuilds, in a fresh World
and in a fresh process, and two Worlds stepped in turn.

Solver settings
---------------
Gravity -9.81 m/s^2; everything else that changes a result (time step, solver
iterations and residual, friction model, contact ERP, self-collision mode) is the
World's :class:`~qdmod.robots.physics.Physics`, recorded by every run. The defaults and
the study behind them are in ``docs/robot-benchmark.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qdmod.checks import check_int, check_non_negative
from qdmod.optional import optional_import

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p

from qdmod.errors import CallOrderError, SimulatorError
from qdmod.robots.builder import BuiltRobot, ShapeCache, build, forget_filters, world_boxes
from qdmod.robots.controller import targets as wave_targets
from qdmod.robots.geometry import Realisation, realise
from qdmod.robots.modules import MAX_TORQUE, RECT_BOX
from qdmod.robots.morphology import Morphology
from qdmod.robots.physics import DEFAULT_PHYSICS, Physics
from qdmod.robots.starts import NOMINAL, Start
from qdmod.robots.terrains import Terrain, make_terrain

#: Gravity along Z (m/s^2).
GRAVITY = -9.81
#: Fastest plausible root speed (m/s). A servo turns at most 6.2 rad/s and a depth-4
#: tree reaches at most about 0.6 m from any joint, so even four joints adding up move
#: the root relative to the robot's centre of mass at under 4 * 6.2 * 0.6 = 15 m/s;
#: gravity adds under 2 m/s over these terrains. Anything faster is an explosion.
MAX_ROOT_SPEED = 20.0
#: Robots added between two rebuilds of a World (see :meth:`World.rebuild`).
REBUILD_EVERY = 1000
#: Steps between two explosion / escape checks (0.1 s).
CHECK_EVERY = 24

#: Status of an evaluation that ran to the end.
STATUS_OK = "ok"
#: Status of an evaluation stopped by :func:`instability` (fitness NaN).
STATUS_UNSTABLE = "unstable"


class World:
    """One PyBullet DIRECT client with a terrain, to which robots are added.

    Parameters
    ----------
    terrain : str or Terrain
        A terrain or its kind name ("flat", "wall", "ripple").
    physics : Physics, optional
        Simulator settings (:data:`~qdmod.robots.physics.DEFAULT_PHYSICS` if None).
    rebuild_every : int
        Rebuild the world (:meth:`rebuild`) before adding a robot once this many robots
        have been added since the last build and none is left in the world.
    **terrain_params : float
        Dimensions overriding the terrain's defaults (with a name only).

    Attributes
    ----------
    client : int
        The PyBullet client id (-1 once closed).
    terrain : Terrain
    physics : Physics
    terrain_bodies : list of int
        Static bodies of the terrain, the ground plane first.
    shapes : ShapeCache
        Collision shapes of robot links.
    robots : list of Robot
        Robots currently in the world.
    evaluations : int
        Evaluations run by :func:`simulate` in this World.
    rebuilds : int
        Times the world was rebuilt.
    """

    def __init__(self, terrain: str | Terrain = "flat", physics: Physics | None = None,
                 rebuild_every: int = REBUILD_EVERY, **terrain_params: float) -> None:
        if physics is None:
            physics = DEFAULT_PHYSICS
        if not isinstance(physics, Physics):
            raise TypeError(f"physics must be a Physics, got {physics!r}")
        self.rebuild_every = check_int("rebuild_every", rebuild_every, 1)
        self.terrain = make_terrain(terrain, **terrain_params)
        self.physics = physics
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise SimulatorError("could not connect to a PyBullet DIRECT server")
        self.robots: list[Robot] = []
        self.evaluations = 0
        self.rebuilds = 0
        self._setup()

    @property
    def timestep(self) -> float:
        """Physics step (s)."""
        return self.physics.timestep

    def _setup(self) -> None:
        """Configures the (empty) client and builds the terrain."""
        c = self.client
        p.setGravity(0.0, 0.0, GRAVITY, physicsClientId=c)
        p.setPhysicsEngineParameter(**self.physics.engine_parameters(),
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        self.terrain_bodies = self.terrain.build(c)
        self.shapes = ShapeCache(c)
        self._added = 0

    def rebuild(self) -> None:
        """Resets the client and builds the terrain again; no robot may be in the world.

        PyBullet frees the memory of a removed body, and of collision shapes, only on
        ``resetSimulation`` (about 2 KB per body and 1.5 KB per link otherwise); the
        World rebuilds itself every ``rebuild_every`` robots for that. A rebuilt World
        is in the same state as a new one, so results do not change.
        """
        self._check_open()
        if self.robots:
            raise CallOrderError(f"remove the {len(self.robots)} robot(s) before rebuilding")
        p.resetSimulation(physicsClientId=self.client)
        self._setup()
        self.rebuilds += 1

    def add(self, robot: Morphology | Realisation, visuals: bool = False,
            start: Start = NOMINAL) -> Robot:
        """Builds a robot at the terrain's spawn pose and returns its handle.

        Parameters
        ----------
        robot : Morphology or Realisation
            A genome (realised here, with the physics'
            :attr:`~qdmod.robots.physics.Physics.servo_base_length`) or an existing
            realisation.
        visuals : bool
            Give the robot coloured visual shapes, for rendering.
        start : Start
            The spawn pose relative to the terrain's (:mod:`qdmod.robots.starts`): a
            horizontal offset and a heading, for robust evaluations and re-evaluations.
        """
        self._check_open()
        realisation = (robot if isinstance(robot, Realisation) else
                       realise(robot, servo_base_length=self.physics.servo_base_length))
        if not self.robots and self._added >= self.rebuild_every:
            self.rebuild()
        spawn = self.terrain.spawn_offset() + np.array([start.dx, start.dy, 0.0])
        if self.terrain.rises_above_spawn:  # rest on a ring or wall, not inside it
            spawn[2] += self.terrain.spawn_lift(*world_boxes(realisation, spawn,
                                                             start.heading))
        built = build(self.client, realisation, spawn, self.shapes, visuals,
                      self.physics.self_collision,
                      friction_anchors=self.physics.friction_anchors,
                      position_gain=self.physics.position_gain,
                      rolling_friction=self.physics.rolling_friction,
                      base_friction=self.physics.base_friction, heading=start.heading)
        self._added += 1
        handle = Robot(self, built, realisation)
        self.robots.append(handle)
        return handle

    def step(self) -> None:
        """Advances the physics by one time step."""
        p.stepSimulation(physicsClientId=self.client)

    def close(self) -> None:
        """Disconnects the client; the World is unusable afterwards."""
        if self.client >= 0:
            p.disconnect(physicsClientId=self.client)
            self.client = -1
            self.robots.clear()

    def _check_open(self) -> None:
        if self.client < 0:
            raise CallOrderError("this World is closed")

    def __enter__(self) -> World:
        """The World, closed on leaving a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Closes the World (:meth:`close`) on leaving a ``with`` block."""
        self.close()

    def __del__(self) -> None:
        """Closes the World when it is garbage-collected."""
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass

    def __repr__(self) -> str:
        """The World as ``World(terrain=..., client=...)``."""
        return f"World(terrain={self.terrain!r}, client={self.client})"


class Robot:
    """A robot in a :class:`World`; made by :meth:`World.add`.

    Attributes
    ----------
    world : World
    body : int
        PyBullet body unique id.
    joints : list of int
        PyBullet joint indices of the servos, in joint order.
    realisation : Realisation
    built : BuiltRobot
        The multibody's pieces (PyBullet links) and disabled collision pairs.
    """

    def __init__(self, world: World, built: BuiltRobot, realisation: Realisation) -> None:
        self.world = world
        self.built = built
        self.body = body = built.body
        self.realisation = realisation
        self.joints = list(built.joints)
        self._group_links = [i for i in built.group_links[1:]]
        self._client = world.client
        self._forces = [MAX_TORQUE] * len(self.joints)
        self._gains = [world.physics.position_gain] * len(self.joints)
        com = p.getDynamicsInfo(body, -1, physicsClientId=self._client)[3:5]
        # Root box centre in the base's inertial (centre-of-mass) frame.
        inv_pos, inv_orn = p.invertTransform(com[0], com[1])
        self._root_in_com = p.multiplyTransforms(inv_pos, inv_orn, list(RECT_BOX.center),
                                                 [0.0, 0.0, 0.0, 1.0])
        self._link_in_com = (inv_pos, inv_orn)

    @property
    def n_joints(self) -> int:
        """Number of servo joints."""
        return len(self.joints)

    def set_targets(self, targets: list[float] | np.ndarray) -> None:
        """Position targets (rad), one per joint, in one motor-control call."""
        if self.joints:
            p.setJointMotorControlArray(self.body, self.joints, p.POSITION_CONTROL,
                                        targetPositions=targets, forces=self._forces,
                                        positionGains=self._gains,
                                        physicsClientId=self._client)

    def step(self) -> None:
        """Advances the whole world by one time step."""
        p.stepSimulation(physicsClientId=self._client)

    def root_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position ``(3,)`` of the root box centre and its orientation ``(4,)``."""
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        pos, orn = p.multiplyTransforms(pos, orn, *self._root_in_com)
        return np.array(pos), np.array(orn)

    def root_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear ``(3,)`` and angular ``(3,)`` velocity of the root box centre."""
        _, lin, ang = self._root_state()
        return np.array(lin), np.array(ang)

    def _root_state(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """Root centre position, linear and angular velocity, as plain tuples."""
        com, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        lin, ang = p.getBaseVelocity(self.body, physicsClientId=self._client)
        pos = p.multiplyTransforms(com, orn, *self._root_in_com)[0]
        rx, ry, rz = pos[0] - com[0], pos[1] - com[1], pos[2] - com[2]
        wx, wy, wz = ang
        vel = (lin[0] + wy * rz - wz * ry, lin[1] + wz * rx - wx * rz,
               lin[2] + wx * ry - wy * rx)
        return pos, vel, ang

    def joint_positions(self) -> np.ndarray:
        """``(n_joints,)`` joint angles (rad)."""
        if not self.joints:
            return np.zeros(0)
        states = p.getJointStates(self.body, self.joints, physicsClientId=self._client)
        return np.array([s[0] for s in states], dtype=np.float64)

    def joint_velocities(self) -> np.ndarray:
        """``(n_joints,)`` joint velocities (rad/s)."""
        if not self.joints:
            return np.zeros(0)
        states = p.getJointStates(self.body, self.joints, physicsClientId=self._client)
        return np.array([s[1] for s in states], dtype=np.float64)

    def link_poses(self) -> np.ndarray:
        """``(n_links, 7)`` world poses of the link frames: position then quaternion.

        Row 0 is the base (the root's module frame), row ``i`` link ``i`` of the
        realisation; the boxes of :meth:`Link.local_boxes` are placed by these poses.
        """
        out = np.empty((len(self.joints) + 1, 7))
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        pos, orn = p.multiplyTransforms(pos, orn, *self._link_in_com)
        out[0, :3], out[0, 3:] = pos, orn
        if self._group_links:
            states = p.getLinkStates(self.body, self._group_links,
                                     computeForwardKinematics=True,
                                     physicsClientId=self._client)
            for i, s in enumerate(states, start=1):
                out[i, :3], out[i, 3:] = s[4], s[5]
        return out

    def remove(self) -> None:
        """Removes the robot from its world (nothing happens if it is gone already)."""
        if self.body >= 0 and self.world.client >= 0:
            p.removeBody(self.body, physicsClientId=self._client)
            forget_filters(self._client, self.built)
        if self in self.world.robots:
            self.world.robots.remove(self)
        self.body = -1


@dataclass
class Trajectory:
    """Recorded link poses for replay.

    Attributes
    ----------
    times : numpy.ndarray
        ``(n,)`` seconds since the start (warm-up included).
    link_poses : numpy.ndarray
        ``(n, n_links, 7)`` link-frame poses as from :meth:`Robot.link_poses`.
    """

    times: np.ndarray
    link_poses: np.ndarray


@dataclass
class SimulationResult:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    fitness : float
        Horizontal straight-line displacement (m) of the root from the end of the
        warm-up to the end; NaN unless ``status`` is "ok".
    descriptors : tuple of int
        ``(realised Rect modules, realised servo modules)``.
    status : str
        "ok" or "unstable".
    error : str or None
        Why the evaluation is unstable.
    info : dict
        ``displacement`` ``(2,)``, ``start`` and ``end`` root positions ``(3,)``,
        ``realised_modules``, ``unrealised_modules``, ``steps``, ``wall_time`` (s).
    trajectory : Trajectory or None
        With ``record_every``.
    """

    fitness: float
    descriptors: tuple[int, int]
    status: str
    error: str | None
    info: dict[str, Any] = field(default_factory=dict)
    trajectory: Trajectory | None = None


def instability(robot: Robot, terrain: Terrain) -> str | None:
    """Why the robot's state is physically impossible, or None if it is fine.

    Checks, on the root: a non-finite position or velocity, a speed above
    :data:`MAX_ROOT_SPEED`, a position outside the terrain area
    (:meth:`Terrain.contains`); and on the robot's contacts, a penetration deeper than
    the world's ``physics.max_penetration`` (modules inside each other or inside the
    terrain; resting contacts penetrate by well under a millimetre, a servo pressing a
    module against another by a few).
    """
    pos, vel, ang = robot._root_state()
    if not math.isfinite(sum(pos) + sum(vel) + sum(ang)):   # NaN and inf propagate
        return "physics state is not finite (NaN or infinite root pose or velocity)"
    speed = math.sqrt(vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2)
    if speed > MAX_ROOT_SPEED:
        return (f"root speed {speed:.3g} m/s exceeds the physically possible "
                f"{MAX_ROOT_SPEED} m/s")
    if not terrain.contains(pos):
        return (f"root left the terrain area at ({pos[0]:.3g}, {pos[1]:.3g}, {pos[2]:.3g}) m "
                f"(|x|, |y| <= {terrain.extent} m, z in [{terrain.floor:.3g} - margin, "
                f"{terrain.top:.3g} + margin])")
    limit = robot.world.physics.max_penetration
    if limit is None:
        return None
    contacts = p.getContactPoints(bodyA=robot.body, physicsClientId=robot._client)
    if contacts:
        deepest = min(contacts, key=lambda c: c[8])
        if -deepest[8] > limit:
            what = ("two of its links" if deepest[2] == robot.body else "the terrain")
            return (f"the robot penetrates {what} by {-1e3 * deepest[8]:.0f} mm, more than "
                    f"the {1e3 * limit:.0f} mm a contact can recover from")
    return None


def _steps(seconds: float, timestep: float, name: str) -> int:
    return round(check_non_negative(f"{name} (seconds)", seconds) / timestep)


def protocol_marks(n_warm: int, n_total: int, record_every: int | None,
                   every_step: bool) -> list[int]:
    """The steps of an evaluation where something happens besides control and physics.

    Checks every :data:`CHECK_EVERY` steps, the end of the warm-up, the end, the recorded
    frames and, with ``every_step`` (an ``on_step`` hook), every step; the steps between
    two marks are plain control and physics.
    """
    marked = {0, n_warm, n_total, *range(0, n_total, CHECK_EVERY)}
    if record_every is not None:
        marked.update(range(0, n_total, record_every))
    if every_step:
        marked.update(range(n_total))
    return sorted(marked)


@dataclass
class Protocol:
    """What :func:`run_protocol` measured of one evaluation."""

    steps: int
    error: str | None
    origin: np.ndarray | None
    end: np.ndarray | None
    trajectory: Trajectory | None


def run_protocol(robot: Any, check: Callable[[], str | None],
                 advance: Callable[[int, int], None], dt: float, n_warm: int, n_total: int,
                 record_every: int | None = None,
                 on_step: Callable[[Any, int], None] | None = None) -> Protocol:
    """Runs the evaluation protocol shared by every engine: checks, marks and records.

    At each mark (:func:`protocol_marks`) the state is checked every
    :data:`CHECK_EVERY` steps and at the end (``check()``: an error message or None;
    the first ends the evaluation), the root's position is taken at the end of the
    warm-up and at the end, link poses are recorded every ``record_every`` steps, and
    ``on_step(robot, k)`` is called; ``advance(k, next_mark)`` then controls and steps
    the engine through the plain steps up to the next mark. ``robot`` has
    ``root_pose()`` and ``link_poses()``.
    """
    marks = protocol_marks(n_warm, n_total, record_every, on_step is not None)
    times: list[float] = []
    poses: list[np.ndarray] = []
    error = None
    origin = end = None
    k = 0
    for i, k in enumerate(marks):
        if k % CHECK_EVERY == 0 or k == n_total:
            error = check()
            if error is not None:
                error = f"at t = {k * dt:.3f} s: {error}"
                break
        if k == n_warm:
            origin = robot.root_pose()[0]
        if record_every is not None and (k % record_every == 0 or k == n_total):
            times.append(k * dt)
            poses.append(robot.link_poses())
        if k == n_total:
            end = robot.root_pose()[0]
            break
        if on_step is not None:
            on_step(robot, k)
        advance(k, marks[i + 1])
    trajectory = (Trajectory(np.array(times), np.array(poses))
                  if record_every is not None else None)
    return Protocol(k, error, origin, end, trajectory)


def protocol_result(measured: Protocol, counts: tuple[int, int], info: dict[str, Any]
                    ) -> SimulationResult:
    """The :class:`SimulationResult` of a measured evaluation (``info`` is completed).

    Unstable on an error; otherwise the fitness is the root's horizontal displacement
    from the end of the warm-up to the end.
    """
    if measured.error is not None:
        return SimulationResult(math.nan, counts, STATUS_UNSTABLE, measured.error, info,
                                measured.trajectory)
    assert measured.origin is not None and measured.end is not None  # reached the end
    displacement = measured.end[:2] - measured.origin[:2]
    info.update(displacement=displacement, start=measured.origin, end=measured.end)
    fitness = float(math.hypot(displacement[0], displacement[1]))
    return SimulationResult(fitness, counts, STATUS_OK, None, info, measured.trajectory)


def simulate(world: World, morphology: Morphology | Realisation, sim_seconds: float = 20.0,
             warmup_seconds: float = 2.0, record_every: int | None = None,
             on_step: Callable[[Robot, int], None] | None = None,
             visuals: bool = False, start: Start = NOMINAL) -> SimulationResult:
    """Evaluates one robot: warm-up, then the measured period, then removal.

    The controllers run from ``t = 0``: the target of step ``k`` is the wave at
    ``t = k * timestep``. Every :data:`CHECK_EVERY` steps and at the end the root is
    checked for a non-finite state, a speed above :data:`MAX_ROOT_SPEED` and leaving
    the terrain area; the first failure ends the evaluation as "unstable"
    (:func:`run_protocol`).

    Parameters
    ----------
    world : World
    morphology : Morphology or Realisation
    sim_seconds, warmup_seconds : float
        Measured and warm-up durations (s).
    record_every : int, optional
        Record link poses every this many steps (8 gives 30 frames/s at 240 Hz),
        including step 0 and the last step.
    on_step : callable, optional
        ``on_step(robot, k)`` before step ``k``: a hook for tests and tools (it may
        change the state, for instance apply forces).
    visuals : bool
        Give the robot visual shapes (for rendering; they do not change the physics).
    start : Start
        The spawn pose relative to the terrain's (see :meth:`World.add`).
    """
    if record_every is not None:
        record_every = check_int("record_every", record_every, 1)
    start_time = time.perf_counter()
    dt = world.timestep
    n_warm = _steps(warmup_seconds, dt, "warmup_seconds")
    n_total = n_warm + _steps(sim_seconds, dt, "sim_seconds")
    robot = world.add(morphology, visuals=visuals, start=start)
    realisation = robot.realisation
    world.evaluations += 1
    t = np.arange(n_total, dtype=np.float64) * dt
    targets = wave_targets(realisation.controllers, t[:, None]).tolist()  # (n_total, joints)
    control, mode, step = p.setJointMotorControlArray, p.POSITION_CONTROL, p.stepSimulation
    body, joints, client = robot.body, robot.joints, world.client
    forces, gains = robot._forces, robot._gains

    def advance(k: int, until: int) -> None:
        if joints:
            for j in range(k, until):
                control(body, joints, mode, targets[j], forces=forces,
                        positionGains=gains, physicsClientId=client)
                step(client)
        else:
            for _ in range(k, until):
                step(client)

    try:
        measured = run_protocol(robot, lambda: instability(robot, world.terrain), advance,
                                dt, n_warm, n_total, record_every, on_step)
    finally:
        robot.remove()
    info: dict[str, Any] = {
        "realised_modules": len(realisation.modules),
        "unrealised_modules": len(realisation.unrealised),
        "steps": measured.steps,
        "wall_time": time.perf_counter() - start_time,
    }
    return protocol_result(measured, realisation.counts, info)
