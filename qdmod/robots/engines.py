"""The physics engines the robot benchmark runs on, by name.

``"pybullet"`` (:mod:`qdmod.robots.simulation`) is the default and the paper suite's
engine; ``"mujoco"`` (:mod:`qdmod.robots.mujoco_world`, the ``qdmod[mujoco]`` extra) is
the second one. A task config without ``engine`` is a PyBullet run (every run recorded
before the MuJoCo engine existed).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: The default engine, the paper's.
PYBULLET = "pybullet"
#: DeepMind's MuJoCo (``pip install 'qdmod[mujoco]'``).
MUJOCO = "mujoco"
#: Every engine, the default first.
ENGINES = (PYBULLET, MUJOCO)


def check_engine(engine: Any) -> str:
    """``engine`` if it names an engine of :data:`ENGINES`, else a ValueError naming them."""
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; valid engines: {', '.join(ENGINES)}")
    return engine


def engine_of_task(task_config: Mapping[str, Any]) -> str:
    """The engine a locomotion task's config records (no ``engine``: PyBullet)."""
    return check_engine(task_config.get("engine", PYBULLET))
