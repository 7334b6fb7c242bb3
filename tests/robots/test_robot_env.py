"""The gymnasium environment: checkers, spaces, action scale, rewards, rendering, versions."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import qdmod
import qdmod.robots.encoding
from qdmod.robots.encoding import to_json
from qdmod.robots.env import (
    MAX_JOINTS,
    ModularRobotEnv,
    ModularRobotEnvV0,
    action_to_targets,
    targets_to_action,
)
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.modules import JOINT_LIMIT
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.operators import MorphologyRepresentation
from qdmod.robots.registration import ENV_ID, ENV_ID_V0

ROOT = Path(__file__).resolve().parents[2]


def walker_targets(env: gym.Env, k: int) -> np.ndarray:
    """The walker's own wave controllers, as position targets (rad) of its two servos."""
    t = (k + 1) * env.unwrapped.frame_skip / 240.0
    return np.clip([0.5 * np.sin(2 * t) - 0.5, 0.5 * np.sin(2 * t + 1.5 * np.pi) - 0.5],
                   -1.57, 1.57)


def random_robots(n: int, seed: int) -> list[Morphology]:
    rng = np.random.default_rng(seed)
    representation = MorphologyRepresentation()
    return [representation.random_one(rng) for _ in range(n)]


def boxes(space: spaces.Dict) -> dict[str, spaces.Box]:
    return {k: s for k, s in space.spaces.items() if isinstance(s, spaces.Box)}


@pytest.mark.parametrize("params", [
    {"render_mode": "rgb_array"},
    {"max_joints": MAX_JOINTS, "terrain": "wall"},
    {"terrain": "ripple", "frame_skip": 4},
])
def test_v1_is_float32_normalised_and_gymnasiums_checker_is_silent(params: dict) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning of make, the checker or a step fails
        env = gym.make(ENV_ID, **params)
        try:
            check_env(env.unwrapped, skip_render_check="render_mode" not in params)
            assert env.action_space == spaces.Box(-1.0, 1.0, env.action_space.shape,
                                                  dtype=np.float32)
            for key, box in boxes(env.observation_space).items():
                assert box.dtype == np.float32, key
                assert np.isfinite(box.low).all() and np.isfinite(box.high).all(), key
            env.action_space.seed(3)
            obs, _ = env.reset(seed=3)
            for _ in range(90):  # random actions: the most violent motions
                obs, _, terminated, _, info = env.step(env.action_space.sample())
                assert env.observation_space.contains(obs) and not terminated, info
                assert all(obs[k].dtype == np.float32 for k in boxes(env.observation_space))
        finally:
            env.close()


def test_stable_baselines3s_checker_is_silent() -> None:
    env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    for params in ({}, {"max_joints": MAX_JOINTS, "terrain": "wall"}):
        env = gym.make(ENV_ID, **params)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                env_checker.check_env(env.unwrapped, warn=True)
        finally:
            env.close()


def test_an_action_is_its_target_scaled_from_the_joint_range() -> None:
    assert action_to_targets(np.array([-1.0, -0.5, 0.0, 1.0, 3.0, -7.0])).tolist() == \
        [-1.57, -0.785, 0.0, 1.57, 1.57, -1.57]
    assert targets_to_action(np.array([-1.57, 0.785, 2.0])).tolist() == [-1.0, 0.5, 1.0]
    assert targets_to_action(np.zeros(2)).dtype == np.float32
    # a v1 action a moves the robot bit for bit as the v0 target 1.57 a (rad)
    robots = [two_servo_walker(), *random_robots(3, 11)]
    with pytest.warns(FutureWarning):
        v0 = ModularRobotEnvV0()
    v1 = ModularRobotEnv(max_joints=MAX_JOINTS)
    rng = np.random.default_rng(4)
    for robot in robots:
        actions = rng.uniform(-1.2, 1.2, (60, MAX_JOINTS)).astype(np.float32)
        v1.reset(options={"morphology": robot})
        v0.reset(options={"morphology": robot})
        for action in actions:
            new = v1.step(action)
            old = v0.step(np.clip(action, -1.0, 1.0).astype(np.float64) * JOINT_LIMIT)
            assert new[1] == old[1]  # rewards and positions: the same float64 physics
            assert np.array_equal(new[4]["displacement"], old[4]["displacement"])
            for key, value in new[0].items():  # observations: v0's, rounded to float32
                assert np.array_equal(value, old[0][key].astype(value.dtype)), key
    v0.close()
    v1.close()
    # a held action brings the servo to 1.57 times it
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    for _ in range(60):  # 2 s
        obs, *_ = env.step(np.array([0.5, -0.25], dtype=np.float32))
    env.close()
    np.testing.assert_allclose(obs["joint_positions"], [0.785, -0.3925], atol=0.03)


def test_the_joint_spaces_have_the_robots_own_size_or_max_joints() -> None:
    env = gym.make(ENV_ID)
    assert env.action_space.shape == (2,) == env.observation_space["joint_mask"].shape
    obs, info = env.reset(seed=0)
    assert obs["joint_mask"].tolist() == [1, 1] and info["joints"] == 2
    big = max(random_robots(20, 2), key=lambda m: ModularRobotEnv.robot_joints(m))
    with pytest.raises(ValueError, match=f"more than max_joints=2 .*max_joints={MAX_JOINTS}"):
        env.reset(options={"morphology": big})
    env.close()
    for robot in random_robots(6, 7):
        own = ModularRobotEnv(morphology=robot)
        _, info = own.reset()
        assert info["joints"] == own.robot.n_joints > 0
        assert own.max_joints == info["joints"]  # as built, not as in the genome
        assert own.action_space.shape == (info["joints"],)
        own.close()
    lone = ModularRobotEnv(morphology=Morphology(Module("rect")))  # no servo: one dummy
    obs, info = lone.reset()
    assert lone.action_space.shape == (1,) and obs["joint_mask"].tolist() == [0]
    lone.step(np.ones(1, dtype=np.float32))
    lone.close()
    with pytest.raises(ValueError, match="max_joints must be"):
        ModularRobotEnv(max_joints=0)
    wide = gym.make(ENV_ID, max_joints=MAX_JOINTS)
    obs, info = wide.reset(options={"morphology": big})
    assert obs["joint_mask"].sum() == info["joints"] and wide.action_space.shape == (19,)
    wide.close()


def test_the_own_joint_count_follows_the_engine() -> None:
    pytest.importorskip("mujoco")
    built = []
    for robot in random_robots(4, 9):
        env = ModularRobotEnv(morphology=robot, engine="mujoco")
        _, info = env.reset()
        assert env.max_joints == max(1, info["joints"])  # one dummy entry without servos
        built.append(info["joints"])
        env.close()
    assert max(built) > 1


def test_the_walker_driven_by_hand_moves_and_returns_add_up() -> None:
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=0)
    assert obs["joint_mask"].tolist() == [1, 1]
    total, steps = 0.0, 0
    truncated = terminated = False
    while not (truncated or terminated):
        action = targets_to_action(walker_targets(env, steps))
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
    env.close()
    assert steps == 600 and truncated and not terminated  # 20 s time limit
    assert info["status"] == "ok" and info["time"] == pytest.approx(20.0)
    assert total == pytest.approx(info["distance"])
    assert info["displacement"][0] > 0.3  # forward along +x
    assert abs(obs["joint_positions"][0]) <= 1.57 + 1e-2


def test_reset_takes_a_morphology_as_json_and_is_deterministic() -> None:
    env = gym.make(ENV_ID, max_joints=MAX_JOINTS)
    lone = Morphology(Module("rect"))
    obs, info = env.reset(seed=1, options={"morphology": to_json(lone)})
    assert obs["joint_mask"].sum() == 0 and info["joints"] == 0
    runs = []
    for _ in range(2):
        env.reset(options={"morphology": to_json(two_servo_walker())})
        runs.append([env.step(np.resize(targets_to_action(walker_targets(env, k)), 19))[0]
                     ["root_position"] for k in range(50)])
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]))
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(env.action_space.shape, np.nan))
    env.close()


def test_rgb_array_frames_show_the_robot() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    # The robot's coloured modules: pixels far from the grey/blue ground palette.
    saturated = (frame.max(axis=2).astype(int) - frame.min(axis=2)) > 100
    assert saturated.sum() > 50


def test_bad_morphologies_and_arguments_are_clear_errors() -> None:
    with pytest.raises(qdmod.robots.encoding.MorphologyError):
        gym.make(ENV_ID).reset(options={"morphology": "{not json"})
    with pytest.raises(ValueError, match="render_mode"):
        ModularRobotEnv(render_mode="depth")
    env = gym.make(ENV_ID, max_joints=1)
    with pytest.raises(ValueError, match="more than max_joints=1"):
        env.reset()


def test_v0_stays_as_it_was_and_says_it_is_deprecated() -> None:
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        env = gym.make(ENV_ID_V0)
    ours = [w for w in got if w.category is FutureWarning]
    assert len(ours) == 1 and str(ours[0].message).startswith(
        f"{ENV_ID_V0} is deprecated: use {ENV_ID}")
    assert ours[0].filename == __file__  # it names the line of gymnasium.make
    assert any(w.category is DeprecationWarning and "out of date" in str(w.message)
               for w in got)  # gymnasium's own, for an id with a newer version
    assert env.action_space == spaces.Box(-1.57, 1.57, (19,), dtype=np.float64)
    assert all(b.dtype == np.float64 for b in boxes(env.observation_space).values())
    assert np.isinf(env.observation_space["joint_velocities"].high).all()
    obs, _ = env.reset(seed=0)
    assert obs["joint_mask"].tolist() == [1, 1] + [0] * 17
    total, steps, info = 0.0, 0, {}
    for steps in range(600):
        obs, reward, terminated, truncated, info = env.step(
            np.resize(walker_targets(env, steps), 19))  # targets in rad, as before
        total += reward
        if terminated or truncated:
            break
    env.close()
    assert truncated and info["displacement"][0] > 0.3
    assert obs["root_position"].dtype == np.float64


def test_make_with_the_qdmod_prefix_needs_no_import() -> None:
    code = textwrap.dedent(f"""
        import json, sys, warnings
        import gymnasium
        before = "qdmod" in sys.modules
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            env = gymnasium.make("qdmod:{ENV_ID}")
            obs, _ = env.reset(seed=0)
            obs, reward, *_ = env.step(env.action_space.sample())
        env.close()
        print(json.dumps({{"before": before, "shape": list(env.action_space.shape),
                           "id": env.spec.id}}))
    """)
    environ = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, env=environ, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout.splitlines()[-1])
    assert got == {"before": False, "shape": [2], "id": ENV_ID}
