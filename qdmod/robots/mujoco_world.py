"""The MuJoCo engine's world, robot handles and locomotion evaluation.

The counterpart of :mod:`qdmod.robots.simulation` (same roles, same
:class:`~qdmod.robots.simulation.SimulationResult`): a :class:`MujocoWorld` holds a
terrain and :class:`~qdmod.robots.mujoco_physics.MujocoPhysics`; :meth:`MujocoWorld.add`
compiles one MuJoCo model of the robot on that terrain
(:mod:`qdmod.robots.mujoco_model`; about 2 ms) with fresh data; :func:`simulate` runs the
wave controllers through the warm-up and the measured period and scores the root's
horizontal displacement.

Determinism: a robot's model is always compiled from the same MJCF text, at the
terrain's nominal spawn pose, and every evaluation starts from MuJoCo's reset state with
the root put at its start, so the same genome and start give the same bits whatever was
evaluated before, and whether or not the model was reused (the starts of a robust fitness
share one model, :meth:`MujocoWorld.reused`; MuJoCo's own computation is deterministic
on one machine).

Instability: a model MuJoCo rejects, a MuJoCo warning (non-finite or huge ``qpos``,
``qvel`` or ``qacc``, after which MuJoCo resets the state; full contact or constraint
buffers), a non-finite or impossibly fast root, a root outside the terrain area, or a
contact deeper than ``physics.max_penetration`` ends the evaluation as "unstable" with
the reason (MuJoCo's own message where MuJoCo gives one); nothing is raised. MuJoCo
itself also prints such a warning on standard error and appends it to
``MUJOCO_LOG.TXT`` in the working directory.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from qdmod.checks import check_int
from qdmod.robots.builder import spawn_frame, world_boxes
from qdmod.robots.controller import targets as wave_targets
from qdmod.robots.geometry import Realisation, matrix_to_quaternion, realise
from qdmod.robots.modules import RECT_BOX
from qdmod.robots.morphology import Morphology
from qdmod.robots.mujoco_model import (
    RobotModel,
    compile_model,
    robot_mjcf,
    terrain_mjcf,
)
from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS, MujocoPhysics, require_mujoco
from qdmod.robots.simulation import (
    MAX_ROOT_SPEED,
    STATUS_UNSTABLE,
    SimulationResult,
    _steps,
    protocol_result,
    run_protocol,
)
from qdmod.robots.starts import NOMINAL, Start
from qdmod.robots.terrains import Terrain, make_terrain

#: MuJoCo warnings that make an evaluation unstable, by their ``mjtWarning`` name.
UNSTABLE_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS",
                     "mjWARN_CONTACTFULL", "mjWARN_CNSTRFULL", "mjWARN_BADCTRL")


class MujocoWorld:
    """A terrain and MuJoCo settings, to which robots are added one model each.

    Parameters
    ----------
    terrain : str or Terrain
        A terrain or its kind name ("flat", "wall", "ripple").
    physics : MujocoPhysics, optional
        MuJoCo settings (:data:`~qdmod.robots.mujoco_physics.DEFAULT_MUJOCO_PHYSICS` if
        None).
    **terrain_params : float
        Dimensions overriding the terrain's defaults (with a name only).

    Attributes
    ----------
    terrain : Terrain
    physics : MujocoPhysics
    evaluations : int
        Evaluations run by :func:`simulate` in this world.
    """

    engine = "mujoco"

    def __init__(self, terrain: str | Terrain = "flat", physics: MujocoPhysics | None = None,
                 **terrain_params: float) -> None:
        self.mujoco: Any = require_mujoco()
        if physics is None:
            physics = DEFAULT_MUJOCO_PHYSICS
        if not isinstance(physics, MujocoPhysics):
            raise TypeError(f"physics must be a MujocoPhysics, got {physics!r}")
        self.terrain = make_terrain(terrain, **terrain_params)
        self.physics = physics
        self.evaluations = 0
        self._terrain_xml = terrain_mjcf(self.terrain)
        self._last: MujocoRobot | None = None

    @property
    def timestep(self) -> float:
        """Physics step (s)."""
        return self.physics.timestep

    def spawn(self, realisation: Realisation, start: Start = NOMINAL) -> np.ndarray:
        """``(3,)`` the robot frame's origin in the world: the spawn point moved by ``start``.

        On a terrain that rises above the spawn point the robot is lifted to rest on it.
        """
        spawn: np.ndarray = self.terrain.spawn_offset() + np.array([start.dx, start.dy, 0.0])
        if self.terrain.rises_above_spawn:  # rest on a ring or wall, not inside it
            spawn[2] += self.terrain.spawn_lift(*world_boxes(realisation, spawn,
                                                             start.heading))
        return spawn

    def mjcf(self, robot: Morphology | Realisation, start: Start = NOMINAL) -> RobotModel:
        """The robot's MJCF at the terrain's spawn pose moved by ``start``."""
        realisation = robot if isinstance(robot, Realisation) else realise(robot)
        return robot_mjcf(realisation, self.spawn(realisation, start), self.physics,
                          self._terrain_xml, start.heading)

    def root_qpos(self, built: RobotModel, realisation: Realisation,
                  start: Start) -> np.ndarray:
        """``(7,)`` the root's free-joint position and quaternion (w x y z) at ``start``.

        Exactly the ``qpos0`` MuJoCo compiles from :meth:`mjcf` at that start (the MJCF
        writes every number with 17 significant digits).
        """
        frame = spawn_frame(self.spawn(realisation, start),
                            start.heading).compose(built.plan.pieces[0].frame)
        x, y, z, w = frame.quaternion()
        qpos: np.ndarray = np.array([*frame.position, w, x, y, z])
        return qpos

    def add(self, robot: Morphology | Realisation, start: Start = NOMINAL) -> MujocoRobot:
        """Compiles the robot on the terrain and returns its handle, at rest at ``start``.

        The model is always compiled at the nominal start and the robot then put at
        ``start`` (:meth:`MujocoRobot.place`), so a robot has one model whatever its
        start. (MuJoCo derives constants such as ``dof_invweight0`` from the pose a model is
        compiled in; compiled at each start they would differ by about 1e-14, which a
        chaotic gait amplifies.)

        Raises
        ------
        ValueError
            With MuJoCo's message if MuJoCo rejects the model (:func:`simulate` records
            that as "unstable").
        """
        realisation = robot if isinstance(robot, Realisation) else realise(robot)
        built = self.mjcf(realisation)
        handle = MujocoRobot(self, built, compile_model(built.xml), realisation)
        if not start.nominal:
            handle.place(self.root_qpos(built, realisation, start))
        return handle

    def reused(self, realisation: Realisation, start: Start = NOMINAL) -> MujocoRobot:
        """:meth:`add`, reusing the model of the realisation this world compiled last.

        The starts of a robust fitness (consecutive simulations of one realisation) share
        one compiled model: the robot is put back at rest at ``start``, the state
        :meth:`add` would give. The handle is the world's, valid until the next call.
        """
        last = self._last
        if last is not None and last.realisation is realisation:
            last.place(self.root_qpos(last.built, realisation, start))
            return last
        self._last = None  # a model MuJoCo rejects leaves no stale robot behind
        self._last = self.add(realisation, start)
        return self._last

    def close(self) -> None:
        """Forgets the reused model (:meth:`reused`); for symmetry with World."""
        self._last = None

    def __repr__(self) -> str:
        """The world as ``MujocoWorld(terrain=...)``."""
        return f"MujocoWorld(terrain={self.terrain!r})"


class MujocoRobot:
    """A compiled robot model and its state; made by :meth:`MujocoWorld.add`.

    Attributes
    ----------
    world : MujocoWorld
    built : RobotModel
        The MJCF and the collision plan.
    model, data : mujoco.MjModel, mujoco.MjData
    realisation : Realisation
    """

    def __init__(self, world: MujocoWorld, built: RobotModel, model: Any,
                 realisation: Realisation) -> None:
        mj = world.mujoco
        self.world = world
        self.built = built
        self.model = model
        self.data = mj.MjData(model)
        self.realisation = realisation
        self._root = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, "piece0")
        self._groups = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, f"piece{i}")
                        for i in built.plan.group_pieces]
        joint_ids = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, j) for j in built.joints]
        self._qpos = np.array([model.jnt_qposadr[j] for j in joint_ids], dtype=np.intp)
        self._qvel = np.array([model.jnt_dofadr[j] for j in joint_ids], dtype=np.intp)
        qpos = self._qpos.tolist()
        # the servo angles as a view of qpos where they lie in joint order (the usual case)
        self._angles: slice | np.ndarray = (
            slice(qpos[0], qpos[0] + len(qpos))
            if qpos and qpos == list(range(qpos[0], qpos[0] + len(qpos))) else self._qpos)
        self._error = np.empty(len(qpos))
        self._robot_geom = np.asarray(model.geom_bodyid) > 0
        self._warnings = [int(getattr(mj.mjtWarning, name)) for name in UNSTABLE_WARNINGS]
        mj.mj_forward(model, self.data)

    @property
    def n_joints(self) -> int:
        """Number of servo joints."""
        return len(self._qpos)

    def place(self, root_qpos: np.ndarray) -> None:
        """Puts the robot at rest with its root at ``root_qpos`` ``(7,)``, joints at 0.

        MuJoCo's whole state is reset (time, velocities, controls, warnings, warm start).
        """
        mj = self.world.mujoco
        mj.mj_resetData(self.model, self.data)
        self.data.qpos[:7] = root_qpos
        mj.mj_forward(self.model, self.data)

    def set_targets(self, targets: list[float] | np.ndarray) -> None:
        """Position targets (rad), one per joint, under the physics' speed cap.

        With ``physics.velocity_cap`` the actuator's target is put within
        ``velocity_cap / servo_gain`` rad of the joint's current angle, so the servo
        drives towards at most the cap (see
        :attr:`~qdmod.robots.mujoco_physics.MujocoPhysics.velocity_cap`).
        """
        if not len(self._qpos):
            return
        cap = self.world.physics.velocity_cap
        if cap is None:
            self.data.ctrl[:] = targets
            return
        reach = cap / self.world.physics.servo_gain
        now, error = self.data.qpos[self._angles], self._error
        np.subtract(targets, now, out=error)
        np.minimum(error, reach, out=error)
        np.maximum(error, -reach, out=error)
        np.add(now, error, out=self.data.ctrl)

    def step(self) -> None:
        """Advances the robot's model by one time step."""
        self.world.mujoco.mj_step(self.model, self.data)

    def remove(self) -> None:
        """Nothing to do: a robot is its own model (for symmetry with PyBullet's Robot)."""

    def root_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position ``(3,)`` of the root box centre and its orientation ``(4,)``.

        The orientation is a quaternion (x, y, z, w), as PyBullet gives it.
        """
        d, b = self.data, self._root
        rotation = d.xmat[b].reshape(3, 3)
        position = d.xpos[b] + rotation @ np.asarray(RECT_BOX.center)
        w, x, y, z = d.xquat[b]
        return position, np.array([x, y, z, w])

    def root_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear ``(3,)`` and angular ``(3,)`` velocity of the root box centre (world)."""
        d, b = self.data, self._root
        rotation = d.xmat[b].reshape(3, 3)
        angular = rotation @ d.qvel[3:6]     # a free joint's angular velocity: body frame
        arm = rotation @ np.asarray(RECT_BOX.center)
        return d.qvel[0:3] + np.cross(angular, arm), angular

    def joint_positions(self) -> np.ndarray:
        """``(n_joints,)`` joint angles (rad)."""
        positions: np.ndarray = self.data.qpos[self._qpos].copy()
        return positions

    def joint_velocities(self) -> np.ndarray:
        """``(n_joints,)`` joint velocities (rad/s)."""
        velocities: np.ndarray = self.data.qvel[self._qvel].copy()
        return velocities

    def link_poses(self) -> np.ndarray:
        """``(n_links, 7)`` world poses of the link frames: position then (x, y, z, w).

        Row ``i`` is link ``i`` of the realisation, as
        :meth:`qdmod.robots.simulation.Robot.link_poses`.
        """
        out = np.empty((len(self._groups), 7))
        for i, b in enumerate(self._groups):
            out[i, :3] = self.data.xpos[b]
            out[i, 3:] = matrix_to_quaternion(self.data.xmat[b].reshape(3, 3))
        return out

    def penetration(self) -> tuple[float, bool]:
        """The deepest contact's penetration and whether it is inside the robot.

        Returns ``(depth, internal)``: the depth in metres (0 without a contact) and
        whether the contact is between two of the robot's bodies (else the terrain).
        """
        n = self.data.ncon
        if not n:
            return 0.0, False
        depth = -np.asarray(self.data.contact.dist[:n])
        k = int(np.argmax(depth))
        g1, g2 = self.data.contact.geom[k]
        return float(max(depth[k], 0.0)), bool(self._robot_geom[g1] and self._robot_geom[g2])

    def terrain_penetration(self) -> float:
        """The deepest contact of the robot with the terrain (m, 0 without one)."""
        n = self.data.ncon
        if not n:
            return 0.0
        geoms = np.asarray(self.data.contact.geom[:n])
        robot = self._robot_geom[geoms]
        with_terrain = robot[:, 0] != robot[:, 1]
        if not with_terrain.any():
            return 0.0
        depth = -np.asarray(self.data.contact.dist[:n])[with_terrain]
        return float(max(depth.max(), 0.0))

    def warning(self) -> str | None:
        """MuJoCo's message for the first instability warning raised so far, or None."""
        mj = self.world.mujoco
        for code in self._warnings:
            stat = self.data.warning[code]
            if stat.number:
                return f"MuJoCo: {mj.mju_warningText(code, stat.lastinfo)}"
        return None


def instability(robot: MujocoRobot, terrain: Terrain) -> str | None:
    """Why the robot's state is impossible, or None if it is fine.

    As :func:`qdmod.robots.simulation.instability` (non-finite or too fast root, root
    outside the terrain area, too deep a contact), and first any MuJoCo warning of
    :data:`UNSTABLE_WARNINGS`, with MuJoCo's message.
    """
    warned = robot.warning()
    if warned is not None:
        return warned
    pos = robot.root_pose()[0]
    vel, ang = robot.root_velocity()
    if not math.isfinite(float(pos.sum() + vel.sum() + ang.sum())):
        return "physics state is not finite (NaN or infinite root pose or velocity)"
    speed = float(np.sqrt(vel @ vel))
    if speed > MAX_ROOT_SPEED:
        return (f"root speed {speed:.3g} m/s exceeds the physically possible "
                f"{MAX_ROOT_SPEED} m/s")
    if not terrain.contains(pos):
        return (f"root left the terrain area at ({pos[0]:.3g}, {pos[1]:.3g}, {pos[2]:.3g}) m "
                f"(|x|, |y| <= {terrain.extent} m, z in [{terrain.floor:.3g} - margin, "
                f"{terrain.top:.3g} + margin])")
    limit = robot.world.physics.max_penetration
    if limit is not None:
        depth, internal = robot.penetration()
        if depth > limit:
            what = "two of its links" if internal else "the terrain"
            return (f"the robot penetrates {what} by {1e3 * depth:.0f} mm, more than "
                    f"the {1e3 * limit:.0f} mm a contact can recover from")
    return None


def simulate(world: MujocoWorld, morphology: Morphology | Realisation,
             sim_seconds: float = 20.0, warmup_seconds: float = 2.0,
             record_every: int | None = None,
             on_step: Callable[[MujocoRobot, int], None] | None = None,
             start: Start = NOMINAL) -> SimulationResult:
    """Evaluates one robot in MuJoCo: warm-up, then the measured period.

    The same protocol as :func:`qdmod.robots.simulation.simulate`: the target of step
    ``k`` is the wave at ``k * timestep``; every :data:`CHECK_EVERY` steps and at the
    end the state is checked (:func:`instability`) and the first failure ends the
    evaluation as "unstable"; a model MuJoCo rejects is "unstable" with MuJoCo's message.

    Parameters
    ----------
    world : MujocoWorld
    morphology : Morphology or Realisation
    sim_seconds, warmup_seconds : float
        Measured and warm-up durations (s).
    record_every : int, optional
        Record link poses every this many steps, including step 0 and the last.
    on_step : callable, optional
        ``on_step(robot, k)`` before step ``k`` (a hook for tests and tools).
    start : Start
        The spawn pose relative to the terrain's.
    """
    if record_every is not None:
        record_every = check_int("record_every", record_every, 1)
    start_time = time.perf_counter()
    dt = world.timestep
    n_warm = _steps(warmup_seconds, dt, "warmup_seconds")
    n_total = n_warm + _steps(sim_seconds, dt, "sim_seconds")
    realisation = (morphology if isinstance(morphology, Realisation)
                   else realise(morphology))
    world.evaluations += 1
    rects, servos = realisation.counts
    info: dict[str, Any] = {"realised_modules": len(realisation.modules),
                            "unrealised_modules": len(realisation.unrealised)}
    try:
        robot = world.reused(realisation, start=start)
    except ValueError as exc:  # MuJoCo rejects the model
        info.update(steps=0, wall_time=time.perf_counter() - start_time)
        message = " ".join(str(exc).split())
        return SimulationResult(math.nan, (rects, servos), STATUS_UNSTABLE,
                                f"MuJoCo rejected the model: {message}", info)
    mj_step, model, data = world.mujoco.mj_step, robot.model, robot.data
    t = np.arange(n_total, dtype=np.float64) * dt
    targets = wave_targets(realisation.controllers, t[:, None])  # (n_total, joints)
    control: Callable[[np.ndarray], None] | None
    if not robot.n_joints:
        control = None
    elif world.physics.velocity_cap is None:
        ctrl = data.ctrl

        def control(row: np.ndarray) -> None:
            ctrl[:] = row
    else:
        control = robot.set_targets

    def advance(k: int, until: int) -> None:
        if control is not None:
            for j in range(k, until):
                control(targets[j])
                mj_step(model, data)
        else:
            for _ in range(k, until):
                mj_step(model, data)

    measured = run_protocol(robot, lambda: instability(robot, world.terrain), advance,
                            dt, n_warm, n_total, record_every, on_step)
    info.update(steps=measured.steps, wall_time=time.perf_counter() - start_time)
    return protocol_result(measured, (rects, servos), info)
