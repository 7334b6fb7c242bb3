"""The modular-robot benchmark: morphology trees, wave controllers, PyBullet simulation.

``qdmod.robots.Locomotion`` is the paper's task (``qdmod.robots.SurrogateLocomotion``
its cheap stand-in for studying the search); ``qdmod.robots.evaluate`` simulates
one robot; ``qdmod.robots.Physics`` holds the simulator settings
(``qdmod.robots.MujocoPhysics`` those of the second engine, MuJoCo);
``gymnasium.make("qdmod/ModularRobot-v1")`` gives the environment. The simulator
(PyBullet) is imported only when one of these is first used.
"""

from __future__ import annotations

from typing import Any

__all__ = ["DEFAULT_MUJOCO_PHYSICS", "DEFAULT_PHYSICS", "ENGINES", "LEGACY_PHYSICS",
           "Locomotion", "Module", "Morphology", "MujocoPhysics", "Physics",
           "SurrogateLocomotion", "WaveController", "evaluate"]

from qdmod.robots.controller import WaveController
from qdmod.robots.engines import ENGINES
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS, MujocoPhysics
from qdmod.robots.physics import DEFAULT_PHYSICS, LEGACY_PHYSICS, Physics


def __getattr__(name: str) -> Any:
    if name in ("Locomotion", "evaluate"):
        from qdmod.robots import locomotion

        return getattr(locomotion, name)
    if name == "SurrogateLocomotion":
        from qdmod.robots.surrogate import SurrogateLocomotion

        return SurrogateLocomotion
    raise AttributeError(f"module 'qdmod.robots' has no attribute {name!r}")
