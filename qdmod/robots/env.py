"""The modular robot as a gymnasium environment, on the benchmark's own simulation code."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from qdmod.checks import check_int
from qdmod.optional import optional_import

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p

from qdmod.errors import CallOrderError
from qdmod.robots.encoding import MorphologyError, from_json
from qdmod.robots.engines import MUJOCO, PYBULLET, check_engine
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.modules import JOINT_LIMIT
from qdmod.robots.morphology import MAX_MODULES, Morphology
from qdmod.robots.mujoco_physics import MujocoPhysics
from qdmod.robots.physics import Physics
from qdmod.robots.registration import ENV_ID
from qdmod.robots.simulation import Robot, World, instability
from qdmod.robots.terrains import make_terrain

if TYPE_CHECKING:
    from qdmod.robots.mujoco_world import MujocoRobot, MujocoWorld

__all__ = ["ENV_ID", "ModularRobotEnv"]


def _morphology(value: Morphology | str | bytes | dict) -> Morphology:
    if isinstance(value, Morphology):
        return value
    if isinstance(value, dict):
        value = json.dumps(value)
    if isinstance(value, str | bytes):
        return from_json(value)
    raise MorphologyError(f"expected a Morphology or its JSON, got {type(value).__name__}")


class ModularRobotEnv(gym.Env):
    """A modular robot on a terrain; the agent sets the servos' position targets.

    The robot is built by the same code as the locomotion task's evaluations (one
    :class:`~qdmod.robots.simulation.World` per environment, with its own PyBullet
    client, or with ``engine="mujoco"`` one
    :class:`~qdmod.robots.mujoco_world.MujocoWorld`). Spaces have a fixed size for any
    morphology of up to ``max_joints`` servos: unused action entries are ignored, and
    the observation's ``joint_mask`` says which joint entries are real.

    Observations (a ``Dict``): ``joint_positions`` and ``joint_velocities``
    ``(max_joints,)``, ``joint_mask`` ``(max_joints,)`` (1 for a real joint),
    ``root_position`` ``(3,)``, ``root_orientation`` ``(4,)`` quaternion (x, y, z, w),
    ``root_linear_velocity`` and ``root_angular_velocity`` ``(3,)``.

    Actions: joint position targets in ``[-1.57, 1.57]`` rad, ``(max_joints,)``; each
    step holds them for ``frame_skip`` physics steps of 1/240 s.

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
    max_joints : int
        Size of the joint spaces (default: the most servos a 20-module robot can have).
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
        morphology: Morphology | str | dict | None = None,
        terrain: str = "flat",
        frame_skip: int = 8,
        max_joints: int = MAX_MODULES - 1,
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
        self.max_joints = check_int("max_joints", max_joints, 0)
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
        n = self.max_joints
        inf = np.inf
        self.action_space = spaces.Box(-JOINT_LIMIT, JOINT_LIMIT, (n,), dtype=np.float64)
        self.observation_space = spaces.Dict({
            "joint_positions": spaces.Box(-np.pi, np.pi, (n,), dtype=np.float64),
            "joint_velocities": spaces.Box(-inf, inf, (n,), dtype=np.float64),
            "joint_mask": spaces.MultiBinary(n),
            "root_position": spaces.Box(-inf, inf, (3,), dtype=np.float64),
            "root_orientation": spaces.Box(-1.0, 1.0, (4,), dtype=np.float64),
            "root_linear_velocity": spaces.Box(-inf, inf, (3,), dtype=np.float64),
            "root_angular_velocity": spaces.Box(-inf, inf, (3,), dtype=np.float64),
        })
        self.robot: Robot | MujocoRobot | None = None
        self._start = np.zeros(2)
        self._distance = 0.0
        self._steps = 0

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
                             f"{self.max_joints}")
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
        targets = np.clip(action[: self.robot.n_joints], -JOINT_LIMIT, JOINT_LIMIT)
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
            "joint_positions": np.clip(positions, -np.pi, np.pi),
            "joint_velocities": velocities,
            "joint_mask": mask,
            "root_position": position,
            "root_orientation": np.clip(orientation, -1.0, 1.0),
            "root_linear_velocity": linear,
            "root_angular_velocity": angular,
        }
        if safe:  # an exploded state may hold NaN: report zeros instead
            obs = {key: np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0)
                   for key, v in obs.items()}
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
