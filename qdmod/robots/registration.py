"""Gymnasium registration of the modular-robot environment (imports no simulator)."""

from __future__ import annotations

import gymnasium as gym

#: The environment's gymnasium id.
ENV_ID = "qdmod/ModularRobot-v0"


def register_env() -> None:
    """Registers :data:`ENV_ID` (20 s episodes at the default 8 physics steps per step)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="qdmod.robots.env:ModularRobotEnv",
                     max_episode_steps=600)
