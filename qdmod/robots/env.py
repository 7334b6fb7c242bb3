"""The modular robot as a gymnasium environment, on the benchmark's own simulation code."""

from __future__ import annotations

import json
import sys
import warnings
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from qdmod.checks import check_int
from qdmod.optional import optional_import

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p

from qdmod.errors import CallOrderError, MorphologyError
from qdmod.robots.encoding import from_json
from qdmod.robots.engines import MUJOCO, PYBULLET, check_engine, realise_for
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.modules import JOINT_LIMIT
from qdmod.robots.morphology import MAX_MODULES, Morphology
from qdmod.robots.mujoco_physics import MujocoPhysics
from qdmod.robots.physics import DEFAULT_PHYSICS, Physics
from qdmod.robots.registration import ENV_ID, ENV_ID_V0
from qdmod.robots.simulation import MAX_ROOT_SPEED, Robot, World, instability
from qdmod.robots.terrains import FALL_MARGIN, FLY_MARGIN, Terrain, make_terrain

if TYPE_CHECKING:
    from qdmod.robots.mujoco_world import MujocoRobot, MujocoWorld

__all__ = [
    "ENV_ID",
    "ENV_ID_V0",
    "JOINT_SPEED_BOUND",
    "MAX_JOINTS",
    "ROOT_ANGULAR_SPEED_BOUND",
    "ModularRobotEnv",
    "ModularRobotEnvV0",
    "action_to_targets",
    "targets_to_action",
]

#: The most servos a robot can have: every module but the Rect root
#: (``max_joints=MAX_JOINTS`` fits any robot, for morphologies swapped at reset).
MAX_JOINTS = MAX_MODULES - 1
#: Bound (rad/s) of the observed joint velocities. The servos are capped at 6.2 rad/s,
#: but contacts push them past it: random actions on 30 random robots reached 10.8 rad/s.
#: Faster values are clipped to the bound.
JOINT_SPEED_BOUND = 50.0
#: Bound (rad/s) of the observed root angular velocity, per axis; the same random
#: actions reached 9.0 rad/s. Faster values are clipped to the bound.
ROOT_ANGULAR_SPEED_BOUND = 50.0


def action_to_targets(action: np.ndarray) -> np.ndarray:
    """The servo position targets (rad) of ``qdmod/ModularRobot-v1`` actions.

    Actions in ``[-1, 1]`` scale linearly to the joint range ``[-1.57, 1.57]`` rad
    (:data:`~qdmod.robots.modules.JOINT_LIMIT`); values outside ``[-1, 1]`` are clipped.
    """
    return np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) * JOINT_LIMIT


def targets_to_action(targets: np.ndarray) -> np.ndarray:
    """The ``qdmod/ModularRobot-v1`` action of servo position targets (rad).

    The inverse of :func:`action_to_targets` up to float32 rounding:
    ``targets / 1.57`` as float32, clipped to ``[-1, 1]``. A ``qdmod/ModularRobot-v0``
    action (targets in rad) converts with it.
    """
    scaled = np.asarray(targets, dtype=np.float64) / JOINT_LIMIT
    return np.clip(scaled, -1.0, 1.0).astype(np.float32)


def _outside_caller() -> int:
    """The ``stacklevel`` of the first caller of the caller outside qdmod and gymnasium.

    A warning of ``ModularRobotEnvV0()`` then names the user's ``gymnasium.make`` line.
    """
    frame, level = sys._getframe(1), 1
    while frame.f_back is not None and frame.f_globals.get("__name__", "").partition(".")[0] \
            in ("qdmod", "gymnasium"):
        frame, level = frame.f_back, level + 1
    return level


def _morphology(value: Morphology | str | bytes | dict[str, Any]) -> Morphology:
    if isinstance(value, Morphology):
        return value
    if isinstance(value, dict):
        value = json.dumps(value)
    if isinstance(value, str | bytes):
        return from_json(value)
    raise MorphologyError(f"expected a Morphology or its JSON, got {type(value).__name__}")


class ModularRobotEnv(gym.Env):
    """A modular robot on a terrain; the agent sets the servos' position targets.

    The environment of ``qdmod/ModularRobot-v1`` (:data:`ENV_ID`). The robot is built
    by the same code as the locomotion task's evaluations (one
    :class:`~qdmod.robots.simulation.World` per environment, with its own PyBullet
    client, or with ``engine="mujoco"`` one
    :class:`~qdmod.robots.mujoco_world.MujocoWorld`). By default the joint spaces have
    the robot's own number of servos; with ``max_joints=N`` they have ``N`` entries for
    any morphology of up to ``N`` servos (a reset may then swap morphologies): unused
    action entries are ignored, and the observation's ``joint_mask`` says which joint
    entries are real.

    Every space is float32 (``joint_mask`` int8) with finite bounds, so gymnasium's
    and Stable-Baselines3's checkers pass without a warning.

    Observations (a ``Dict``; ``gymnasium.wrappers.FlattenObservation`` makes one
    vector of it): ``joint_positions`` ``(max_joints,)`` in ``[-pi, pi]`` rad,
    ``joint_velocities`` ``(max_joints,)`` in ``[-50, 50]`` rad/s
    (:data:`JOINT_SPEED_BOUND`), ``joint_mask`` ``(max_joints,)`` (1 for a real
    joint), ``root_position`` ``(3,)`` within the terrain area (leaving it ends the
    episode), ``root_orientation`` ``(4,)`` quaternion (x, y, z, w),
    ``root_linear_velocity`` ``(3,)`` in ``[-20, 20]`` m/s
    (:data:`~qdmod.robots.simulation.MAX_ROOT_SPEED`; faster ends the episode) and
    ``root_angular_velocity`` ``(3,)`` in ``[-50, 50]`` rad/s
    (:data:`ROOT_ANGULAR_SPEED_BOUND`). Other values beyond a bound are clipped to it.

    Actions: ``(max_joints,)`` in ``[-1, 1]``, scaled linearly to the joint range: the
    servo's position target is ``1.57 * action`` rad (:func:`action_to_targets`;
    :func:`targets_to_action` goes back), values outside ``[-1, 1]`` are clipped. Each
    step holds the targets for ``frame_skip`` physics steps of 1/240 s. An action
    ``a`` here moves the robot bit for bit as the target ``1.57 * a`` rad in
    ``qdmod/ModularRobot-v0`` (:class:`ModularRobotEnvV0`).

    Reward: forward progress, the increase of the root's horizontal distance from
    where it started, so an episode's return is the final distance (the benchmark's
    fitness without its warm-up). ``info`` holds ``displacement`` ``(2,)``,
    ``distance``, ``time`` and ``status``; an episode terminates when the physics
    explodes or the robot leaves the terrain (``status`` "unstable").

    Parameters
    ----------
    morphology : Morphology or JSON, optional
        The robot (default: :func:`~qdmod.robots.examples.two_servo_walker`); a reset
        may give another through ``options={"morphology": ...}``.
    terrain : {"flat", "wall", "ripple"}
    frame_skip : int
        Physics steps per environment step (8: 30 steps per simulated second).
    max_joints : int, optional
        Size of the joint spaces, at least 1. None (the default): the number of servos
        the robot given here has once built (modules that would overlap are not
        built; one ignored entry for a robot without servos, as gymnasium has no empty
        ``MultiBinary``). :data:`MAX_JOINTS` (19) fits every robot, for resets to other
        morphologies.
    render_mode : {"rgb_array"}, optional
        Renders through PyBullet's software renderer.
    width, height : int
        Size of rendered frames.
    terrain_params : dict, optional
        Dimensions overriding the terrain's defaults.
    physics : Physics or MujocoPhysics, optional
        Simulator settings of the engine (:data:`~qdmod.robots.physics.DEFAULT_PHYSICS`
        or :data:`~qdmod.robots.mujoco_physics.DEFAULT_MUJOCO_PHYSICS` by default).
    engine : {"pybullet", "mujoco"}
        The physics engine (:mod:`qdmod.robots.engines`). With MuJoCo the servo targets
        are re-applied every physics step, so the speed cap follows the joint
        (:meth:`~qdmod.robots.mujoco_world.MujocoRobot.set_targets`); rendering is
        PyBullet's only.
    """

    # an instance attribute in gymnasium's Env: __init__ sets this env's own render_fps
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 30}  # noqa: RUF012

    def __init__(
        self,
        morphology: Morphology | str | dict[str, Any] | None = None,
        terrain: str = "flat",
        frame_skip: int = 8,
        max_joints: int | None = None,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        terrain_params: dict[str, float] | None = None,
        physics: Physics | MujocoPhysics | None = None,
        engine: str = PYBULLET,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} "
                             f"or None, got {render_mode!r}")
        self.engine = check_engine(engine)
        if engine == MUJOCO and render_mode is not None:
            raise ValueError("render_mode: rendering needs engine='pybullet' (the MuJoCo "
                             "engine does not render yet)")
        self.frame_skip = check_int("frame_skip", frame_skip, 1)
        if max_joints is not None:  # gymnasium has no empty MultiBinary space
            check_int("max_joints", max_joints, 1)
        self.width, self.height = check_int("width", width, 1), check_int("height", height, 1)
        self.morphology = two_servo_walker() if morphology is None else _morphology(morphology)
        self.render_mode = render_mode
        ground = make_terrain(terrain, **(terrain_params or {}))
        self.world: World | MujocoWorld
        if engine == MUJOCO:
            from qdmod.robots.mujoco_world import MujocoWorld

            if physics is not None and not isinstance(physics, MujocoPhysics):
                raise TypeError(f"physics of engine 'mujoco' must be a MujocoPhysics, "
                                f"got {physics!r}")
            self.world = MujocoWorld(ground, physics=physics)
        else:
            if physics is not None and not isinstance(physics, Physics):
                raise TypeError(f"physics of engine 'pybullet' must be a Physics, "
                                f"got {physics!r}")
            self.world = World(ground, physics=physics)
        self.metadata = {**self.metadata,
                         "render_fps": round(1.0 / (self.world.timestep * frame_skip))}
        #: Size of the joint spaces.
        self.max_joints = (max(1, self._own_joints()) if max_joints is None
                           else int(max_joints))
        self.action_space, observation = self._spaces(self.max_joints, ground)
        self.observation_space = observation
        #: The observation's Box spaces, which observations are clipped to and cast to.
        self._boxes = {key: space for key, space in observation.spaces.items()
                       if isinstance(space, spaces.Box)}
        self.robot: Robot | MujocoRobot | None = None
        self._start = np.zeros(2)
        self._distance = 0.0
        self._steps = 0

    def _own_joints(self) -> int:
        """How many servos the robot has once built (the engine's realisation)."""
        return self.robot_joints(self.morphology, self.world.physics)

    @staticmethod
    def robot_joints(morphology: Morphology | str | dict[str, Any],
                     physics: Physics | MujocoPhysics = DEFAULT_PHYSICS) -> int:
        """The number of servos of ``morphology`` once built under ``physics``.

        The size of the joint spaces of an environment made without ``max_joints``
        (PyBullet's default physics unless told); servos that would overlap another
        module or the ground are not built, so this may be less than the genome's
        servo modules.
        """
        return realise_for(_morphology(morphology), physics).counts[1]

    def _spaces(self, n: int, terrain: Terrain) -> tuple[spaces.Box, spaces.Dict]:
        """The action and observation spaces for ``n`` joints on ``terrain``."""
        f32 = np.float32
        low_z = terrain.floor - FALL_MARGIN
        high_z = terrain.top + FLY_MARGIN
        extent = terrain.extent
        action = spaces.Box(-1.0, 1.0, (n,), dtype=f32)
        observation = spaces.Dict({
            "joint_positions": spaces.Box(-np.pi, np.pi, (n,), dtype=f32),
            "joint_velocities": spaces.Box(-JOINT_SPEED_BOUND, JOINT_SPEED_BOUND, (n,),
                                           dtype=f32),
            "joint_mask": spaces.MultiBinary(n),
            "root_position": spaces.Box(np.array([-extent, -extent, low_z], dtype=f32),
                                        np.array([extent, extent, high_z], dtype=f32),
                                        dtype=f32),
            "root_orientation": spaces.Box(-1.0, 1.0, (4,), dtype=f32),
            "root_linear_velocity": spaces.Box(-MAX_ROOT_SPEED, MAX_ROOT_SPEED, (3,),
                                               dtype=f32),
            "root_angular_velocity": spaces.Box(-ROOT_ANGULAR_SPEED_BOUND,
                                                ROOT_ANGULAR_SPEED_BOUND, (3,), dtype=f32),
        })
        return action, observation

    def _targets(self, action: np.ndarray) -> np.ndarray:
        """Position targets (rad) of the robot's joints from a checked action."""
        assert self.robot is not None
        return action_to_targets(action[: self.robot.n_joints])

    # -- gymnasium API ---------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Builds the robot afresh at the terrain's start.

        ``options["morphology"]`` replaces it. The physics is deterministic: the seed
        only seeds ``np_random``.
        """
        super().reset(seed=seed)
        if options and options.get("morphology") is not None:
            self.morphology = _morphology(options["morphology"])
        if self.robot is not None:
            self.robot.remove()
        if isinstance(self.world, World):
            self.robot = self.world.add(self.morphology,
                                        visuals=self.render_mode is not None)
        else:
            self.robot = self.world.add(self.morphology)
        if self.robot.n_joints > self.max_joints:
            n = self.robot.n_joints
            self.robot.remove()
            self.robot = None
            raise ValueError(f"the morphology has {n} servos, more than max_joints="
                             f"{self.max_joints} (make the environment with max_joints="
                             f"{MAX_JOINTS} to reset to any robot)")
        self._start = self.robot.root_pose()[0][:2].copy()
        self._distance = 0.0
        self._steps = 0
        return self._observation(), self._info("ok")

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Holds the targets for ``frame_skip`` physics steps."""
        if self.robot is None:
            raise CallOrderError("call reset() before step()")
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (self.max_joints,):
            raise ValueError(f"action must have shape ({self.max_joints},), got {action.shape}")
        if not np.isfinite(action).all():
            raise ValueError("action contains NaN or infinite targets")
        targets = self._targets(action)
        robot = self.robot
        if isinstance(robot, Robot):
            robot.set_targets(targets.tolist())
            for _ in range(self.frame_skip):
                robot.step()
        else:
            for _ in range(self.frame_skip):  # the speed cap follows the joint angle
                robot.set_targets(targets)
                robot.step()
        self._steps += 1
        problem = self._instability()
        if problem is not None:
            return self._observation(safe=True), 0.0, True, False, self._info("unstable",
                                                                              problem)
        distance = float(np.linalg.norm(self.robot.root_pose()[0][:2] - self._start))
        reward = distance - self._distance
        self._distance = distance
        return self._observation(), reward, False, False, self._info("ok")

    def _instability(self) -> str | None:
        """Why the robot's state is impossible (the engine's check), or None."""
        robot = self.robot
        if isinstance(robot, Robot):
            return instability(robot, self.world.terrain)
        from qdmod.robots.mujoco_world import instability as mujoco_instability

        assert robot is not None
        return mujoco_instability(robot, self.world.terrain)

    def render(self) -> np.ndarray | None:
        """An ``(height, width, 3)`` uint8 frame from a camera following the robot."""
        if self.render_mode != "rgb_array" or not isinstance(self.world, World):
            return None
        target = [0.0, 0.0, 0.0] if self.robot is None else self.robot.root_pose()[0].tolist()
        view = p.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=target, distance=0.8, yaw=35.0, pitch=-30.0, roll=0.0,
            upAxisIndex=2, physicsClientId=self.world.client)
        projection = p.computeProjectionMatrixFOV(
            fov=60.0, aspect=self.width / self.height, nearVal=0.01, farVal=50.0,
            physicsClientId=self.world.client)
        _, _, rgba, _, _ = p.getCameraImage(
            self.width, self.height, view, projection, renderer=p.ER_TINY_RENDERER,
            physicsClientId=self.world.client)
        return np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3]

    def close(self) -> None:
        """Releases the PyBullet client (nothing to release for MuJoCo)."""
        if self.robot is not None and (not isinstance(self.world, World)
                                       or self.world.client >= 0):
            self.robot.remove()
        self.robot = None
        self.world.close()

    # -- helpers ---------------------------------------------------------------------

    def _observation(self, safe: bool = False) -> dict[str, np.ndarray]:
        n = self.max_joints
        robot = self.robot
        assert robot is not None
        positions, velocities = np.zeros(n), np.zeros(n)
        mask = np.zeros(n, dtype=np.int8)
        k = robot.n_joints
        positions[:k] = robot.joint_positions()
        velocities[:k] = robot.joint_velocities()
        mask[:k] = 1
        position, orientation = robot.root_pose()
        linear, angular = robot.root_velocity()
        obs = {
            "joint_positions": positions,
            "joint_velocities": velocities,
            "root_position": position,
            "root_orientation": orientation,
            "root_linear_velocity": linear,
            "root_angular_velocity": angular,
        }
        for key, value in obs.items():  # every Box: within its bounds, of its dtype
            box = self._boxes[key]
            value = np.clip(value, box.low, box.high)
            if safe:  # an exploded state may hold NaN: report zeros instead
                value = np.clip(np.nan_to_num(value, nan=0.0, posinf=0.0, neginf=0.0),
                                box.low, box.high)
            obs[key] = value.astype(box.dtype, copy=False)
        obs["joint_mask"] = mask
        return obs

    def _info(self, status: str, error: str | None = None) -> dict[str, Any]:
        assert self.robot is not None
        position = self.robot.root_pose()[0][:2]
        info: dict[str, Any] = {
            "displacement": np.nan_to_num(position - self._start),
            "distance": self._distance,
            "time": self._steps * self.frame_skip * self.world.timestep,
            "status": status,
            "realised_modules": len(self.robot.realisation.modules),
            "joints": self.robot.n_joints,
        }
        if error is not None:
            info["error"] = error
        return info


class ModularRobotEnvV0(ModularRobotEnv):
    """Deprecated: the environment of ``qdmod/ModularRobot-v0`` (:data:`ENV_ID_V0`).

    Kept, unchanged, for code written against it: actions are the position targets in
    rad, in ``[-1.57, 1.57]`` (clipped there), spaces are float64 with infinite bounds
    on velocities and the root position, and ``max_joints`` defaults to
    :data:`MAX_JOINTS` (19) whatever the robot. The same robot, terrain and actions
    give bit for bit the episodes the environment gave before ``qdmod/ModularRobot-v1``
    (:class:`ModularRobotEnv`), which it differs from only in these spaces: a v0 action
    ``t`` moves the robot exactly as the v1 action ``t / 1.57``
    (:func:`targets_to_action`). Making it warns once per call site (a
    ``FutureWarning``), besides gymnasium's own note that the id is out of date.
    """

    def __init__(self, morphology: Morphology | str | dict[str, Any] | None = None,
                 terrain: str = "flat", frame_skip: int = 8,
                 max_joints: int | None = MAX_JOINTS, **kwargs: Any) -> None:
        warnings.warn(f"{ENV_ID_V0} is deprecated: use {ENV_ID}, whose actions are in "
                      f"[-1, 1] (target / {JOINT_LIMIT} rad), whose spaces are float32 "
                      f"and whose joint spaces have the robot's own size (max_joints="
                      f"{MAX_JOINTS} for v0's size); see qdmod.robots.env",
                      FutureWarning, stacklevel=_outside_caller())
        super().__init__(morphology, terrain, frame_skip, max_joints, **kwargs)

    def _spaces(self, n: int, terrain: Terrain) -> tuple[spaces.Box, spaces.Dict]:
        inf, f64 = np.inf, np.float64
        action = spaces.Box(-JOINT_LIMIT, JOINT_LIMIT, (n,), dtype=f64)
        observation = spaces.Dict({
            "joint_positions": spaces.Box(-np.pi, np.pi, (n,), dtype=f64),
            "joint_velocities": spaces.Box(-inf, inf, (n,), dtype=f64),
            "joint_mask": spaces.MultiBinary(n),
            "root_position": spaces.Box(-inf, inf, (3,), dtype=f64),
            "root_orientation": spaces.Box(-1.0, 1.0, (4,), dtype=f64),
            "root_linear_velocity": spaces.Box(-inf, inf, (3,), dtype=f64),
            "root_angular_velocity": spaces.Box(-inf, inf, (3,), dtype=f64),
        })
        return action, observation

    def _targets(self, action: np.ndarray) -> np.ndarray:
        assert self.robot is not None
        targets: np.ndarray = np.clip(action[: self.robot.n_joints], -JOINT_LIMIT, JOINT_LIMIT)
        return targets
