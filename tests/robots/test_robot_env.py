"""The gymnasium environment: checker, spaces, rewards, rendering, morphology options."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import qdmod
import qdmod.robots.encoding
from qdmod.robots.encoding import to_json
from qdmod.robots.env import ModularRobotEnv
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.morphology import Module, Morphology


def walker_targets(env, k: int) -> np.ndarray:
    """The walker's own wave controllers, as actions."""
    t = (k + 1) * env.unwrapped.frame_skip / 240.0
    action = np.zeros(env.action_space.shape)
    action[0] = np.clip(0.5 * np.sin(2 * t) - 0.5, -1.57, 1.57)
    action[1] = np.clip(0.5 * np.sin(2 * t + 1.5 * np.pi) - 0.5, -1.57, 1.57)
    return action


def test_registered_on_import_and_passes_the_checker() -> None:
    assert qdmod.robots.registration.ENV_ID in gym.registry
    env = gym.make("qdmod/ModularRobot-v0", render_mode="rgb_array")
    try:
        check_env(env.unwrapped, skip_render_check=False)
    finally:
        env.close()


def test_the_walker_driven_by_hand_moves_and_returns_add_up() -> None:
    env = gym.make("qdmod/ModularRobot-v0")
    obs, info = env.reset(seed=0)
    assert obs["joint_mask"].tolist() == [1, 1] + [0] * 17
    total, steps = 0.0, 0
    truncated = terminated = False
    while not (truncated or terminated):
        obs, reward, terminated, truncated, info = env.step(walker_targets(env, steps))
        total += reward
        steps += 1
    env.close()
    assert steps == 600 and truncated and not terminated  # 20 s time limit
    assert info["status"] == "ok" and info["time"] == pytest.approx(20.0)
    assert total == pytest.approx(info["distance"])
    assert info["displacement"][0] > 0.3  # forward along +x
    assert abs(obs["joint_positions"][0]) <= 1.57 + 1e-2


def test_reset_takes_a_morphology_as_json_and_is_deterministic() -> None:
    env = gym.make("qdmod/ModularRobot-v0")
    lone = Morphology(Module("rect"))
    obs, info = env.reset(seed=1, options={"morphology": to_json(lone)})
    assert obs["joint_mask"].sum() == 0 and info["joints"] == 0
    runs = []
    for _ in range(2):
        env.reset(options={"morphology": to_json(two_servo_walker())})
        runs.append([env.step(walker_targets(env, k))[0]["root_position"] for k in range(50)])
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]))
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(env.action_space.shape, np.nan))
    env.close()


def test_rgb_array_frames_show_the_robot() -> None:
    env = gym.make("qdmod/ModularRobot-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    # The robot's coloured modules: pixels far from the grey/blue ground palette.
    saturated = (frame.max(axis=2).astype(int) - frame.min(axis=2)) > 100
    assert saturated.sum() > 50


def test_bad_morphologies_and_arguments_are_clear_errors() -> None:
    with pytest.raises(qdmod.robots.encoding.MorphologyError):
        gym.make("qdmod/ModularRobot-v0").reset(options={"morphology": "{not json"})
    with pytest.raises(ValueError, match="render_mode"):
        ModularRobotEnv(render_mode="depth")
    env = gym.make("qdmod/ModularRobot-v0", max_joints=1)
    with pytest.raises(ValueError, match="more than max_joints=1"):
        env.reset()
