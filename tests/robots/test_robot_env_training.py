"""The gymnasium environment trains end to end: a seeded random search on a linear policy.

No torch: the policy is ``tanh(W obs + b)`` on the flattened observation (gymnasium's
``FlattenObservation``), improved by a (1+1) random search, a hill climber that keeps a
Gaussian perturbation of ``(W, b)`` whenever it walks further in one episode. Eleven
episodes of 45 steps (1.5 s each) are 495 environment steps.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import FlattenObservation

import qdmod  # noqa: F401  (registers the environment)
from qdmod.robots.registration import ENV_ID

STEPS = 45
ITERATIONS = 10
SIGMA = 0.5


def episode(env: gym.Env, weights: np.ndarray, bias: np.ndarray, seed: int) -> float:
    """The return of one episode of the linear policy."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action = np.tanh(weights @ obs + bias).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total


def hill_climb(seed: int) -> tuple[list[float], np.ndarray, np.ndarray, int]:
    """Best return after each iteration, the final policy and the steps taken."""
    env = FlattenObservation(gym.make(ENV_ID, max_episode_steps=STEPS))
    assert env.observation_space.dtype == np.float32
    n_actions, n_obs = env.action_space.shape[0], env.observation_space.shape[0]
    rng = np.random.default_rng(seed)
    weights, bias = np.zeros((n_actions, n_obs)), np.zeros(n_actions)
    best = [episode(env, weights, bias, seed)]
    for _ in range(ITERATIONS):
        w = weights + rng.normal(0.0, SIGMA, weights.shape)
        b = bias + rng.normal(0.0, SIGMA, bias.shape)
        got = episode(env, w, b, seed)
        if got > best[-1]:
            weights, bias = w, b
        best.append(max(got, best[-1]))
    env.close()
    return best, weights, bias, (ITERATIONS + 1) * STEPS


def test_a_random_search_trains_a_linear_policy_deterministically() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the environment and its wrapper warn of nothing
        best, weights, bias, steps = hill_climb(seed=1)
        again = hill_climb(seed=1)
        other = hill_climb(seed=2)
    assert steps == 495
    # The zero policy holds the servos at 0 rad: the robot stays where it landed.
    assert abs(best[0]) < 0.01
    # A few hundred steps find a policy that moves the robot more than 5 cm in 1.5 s.
    assert best[-1] > best[0] + 0.05, best
    assert np.all(np.diff(best) >= 0) and best[-1] > best[1]  # it climbs, not one lucky draw
    # Seeded determinism: the same seed the same search, bit for bit; another seed another.
    assert best == again[0] and np.array_equal(weights, again[1])
    assert best != other[0]
    # The found policy is a real one: a fresh environment gives it the same return.
    env = FlattenObservation(gym.make(ENV_ID, max_episode_steps=STEPS))
    assert episode(env, weights, bias, seed=1) == best[-1]
    env.close()
