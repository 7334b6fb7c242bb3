"""Replaying a robot's evaluation as images: a PNG sequence or an animated GIF.

The replay re-runs the evaluation (the simulation is deterministic, so it is the same
run as the recorded one) and renders every ``frame_every``-th physics step through
PyBullet's software renderer, with a camera that follows the root.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from qdmod.checks import check_int
from qdmod.optional import optional_import

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p
with optional_import("PIL", extra="robots", purpose="the robot replay (qdmod replay)"):
    from PIL import Image

from qdmod.errors import SimulatorError
from qdmod.robots.morphology import Morphology
from qdmod.robots.physics import Physics
from qdmod.robots.simulation import Robot, SimulationResult, World, simulate
from qdmod.robots.terrains import make_terrain


def camera_frame(robot: Robot, width: int = 480, height: int = 360,
                 distance: float = 0.9, yaw: float = 35.0, pitch: float = -30.0) -> np.ndarray:
    """An ``(height, width, 3)`` uint8 view of ``robot``'s world, centred on its root."""
    client = robot.world.client
    view = p.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=robot.root_pose()[0].tolist(), distance=distance, yaw=yaw,
        pitch=pitch, roll=0.0, upAxisIndex=2, physicsClientId=client)
    projection = p.computeProjectionMatrixFOV(
        fov=60.0, aspect=width / height, nearVal=0.01, farVal=50.0, physicsClientId=client)
    _, _, rgba, _, _ = p.getCameraImage(width, height, view, projection,
                                        renderer=p.ER_TINY_RENDERER, physicsClientId=client)
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3]


def terrain_picture(terrain: str = "flat", width: int = 800, height: int = 500,
                    distance: float = 4.0, pitch: float = -40.0,
                    terrain_params: dict[str, float] | None = None) -> np.ndarray:
    """An overview of a terrain with the two-servo walker at the start, as a uint8 image."""
    from qdmod.robots.examples import two_servo_walker

    with World(make_terrain(terrain, **(terrain_params or {}))) as world:
        robot = world.add(two_servo_walker(), visuals=True)
        return camera_frame(robot, width, height, distance=distance, yaw=30.0, pitch=pitch)


def render_frames(
    morphology: Morphology,
    terrain: str = "flat",
    sim_seconds: float = 20.0,
    warmup_seconds: float = 2.0,
    fps: int = 15,
    width: int = 480,
    height: int = 360,
    terrain_params: dict[str, float] | None = None,
    physics: Physics | None = None,
) -> tuple[list[np.ndarray], SimulationResult]:
    """Frames of the robot's evaluation at ``fps`` frames per simulated second.

    The robot is simulated under ``physics`` (a run's own settings; the default ones if
    None).
    """
    fps = check_int("fps", fps, 1, 240)
    frames: list[np.ndarray] = []
    with World(make_terrain(terrain, **(terrain_params or {})), physics=physics) as world:
        every = max(1, round(1.0 / (world.timestep * fps)))

        def grab(robot: Robot, k: int) -> None:
            if k % every == 0:
                frames.append(camera_frame(robot, width, height))

        result = simulate(world, morphology, sim_seconds, warmup_seconds, on_step=grab,
                          visuals=True)
    return frames, result


def robot_picture(morphology: Morphology, terrain: str = "flat", warmup_seconds: float = 2.0,
                  width: int = 480, height: int = 360,
                  terrain_params: dict[str, float] | None = None,
                  physics: Physics | None = None) -> np.ndarray:
    """A still of the robot standing on ``terrain`` once settled.

    An ``(height, width, 3)`` uint8 image, taken after the warm-up of the robot's
    evaluation, under ``physics``.
    """
    frames: list[np.ndarray] = []
    with World(make_terrain(terrain, **(terrain_params or {})), physics=physics) as world:
        last = max(1, round(warmup_seconds / world.timestep)) - 1

        def grab(robot: Robot, k: int) -> None:
            if k == last:
                frames.append(camera_frame(robot, width, height))

        simulate(world, morphology, 0.0, max(warmup_seconds, world.timestep), on_step=grab,
                 visuals=True)
    if not frames:
        raise SimulatorError("the robot's warm-up ended before its picture was taken "
                           "(it became unstable)")
    return frames[0]


def save_frames(frames: list[np.ndarray], out: str | Path, fps: int = 15) -> Path:
    """Writes ``out.gif`` as an animated GIF, or a directory of numbered PNGs."""
    out = Path(out)
    if not frames:
        raise ValueError("no frames to save")
    images = [Image.fromarray(f) for f in frames]
    if out.suffix.lower() == ".gif":
        out.parent.mkdir(parents=True, exist_ok=True)
        images[0].save(out, save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0, optimize=True)
    else:
        out.mkdir(parents=True, exist_ok=True)
        for i, image in enumerate(images):
            image.save(out / f"frame_{i:05d}.png")
    return out
