"""Gymnasium registration of the modular-robot environment (imports no simulator).

``import qdmod`` registers the ids (gymnasium 1.x has no plugin entry points that
could do it on ``import gymnasium``); without it, ``gymnasium.make("qdmod:" + ENV_ID)``
imports qdmod first, which also works in subprocess vector environments.
"""

from __future__ import annotations

import gymnasium as gym

#: The environment's gymnasium id: float32 spaces, actions in [-1, 1].
ENV_ID = "qdmod/ModularRobot-v1"
#: The deprecated first version: actions in rad, float64 spaces, 19 joint entries.
ENV_ID_V0 = "qdmod/ModularRobot-v0"


def register_env() -> None:
    """Registers :data:`ENV_ID` and :data:`ENV_ID_V0`; ids already registered stay.

    Both have 20 s episodes (600 steps at the default 8 physics steps per step).
    """
    for env_id, entry_point in ((ENV_ID_V0, "qdmod.robots.env:ModularRobotEnvV0"),
                                (ENV_ID, "qdmod.robots.env:ModularRobotEnv")):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=600)
