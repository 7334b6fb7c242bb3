"""The gymnasium environment driven by a hand-written controller, rendered to a GIF.

`gymnasium.make("qdmod/ModularRobot-v1")` is the benchmark's robot and simulation as a
gymnasium environment (registered by `import qdmod`; without it, make
`"qdmod:qdmod/ModularRobot-v1"`). Its default robot is the two-servo walker
(`qdmod.robots.examples.two_servo_walker`); pass any morphology with
`gymnasium.make(..., morphology=...)`. Actions are in [-1, 1], one per servo of the
robot: the servo's position target is 1.57 times the action (rad);
`qdmod.robots.env.targets_to_action` turns targets into actions. Observations include
a `joint_mask` saying which joint entries are real. The reward is forward progress, so
the return is the distance walked.

The controller below is a travelling wave written by hand: every servo follows
0.5 sin(2 t + phase) - 0.5 rad, each one 3/2 pi behind the one before it.

    python examples/gym_controller_gif.py [OUT_DIR]                              # 20 s episode
    QDMOD_EXAMPLE_BUDGET=smoke python examples/gym_controller_gif.py [OUT_DIR]   # 2 s

Writes OUT_DIR/walker.gif (default `runs/examples/gym`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import gymnasium
import numpy as np

import qdmod  # noqa: F401  (registers qdmod/ModularRobot-v1)
from qdmod.robots.env import targets_to_action
from qdmod.robots.replay import save_frames

SMOKE = os.environ.get("QDMOD_EXAMPLE_BUDGET") == "smoke"
SECONDS = 2.0 if SMOKE else 20.0
FRAME_EVERY = 2  # environment steps per GIF frame


def wave(t: float, joint_mask: np.ndarray) -> np.ndarray:
    """Position targets of a travelling wave over the robot's real joints."""
    phases = 1.5 * np.pi * np.arange(len(joint_mask))
    return np.where(joint_mask == 1, 0.5 * np.sin(2.0 * t - phases) - 0.5, 0.0)


def main(out: Path) -> None:
    env = gymnasium.make("qdmod/ModularRobot-v1", render_mode="rgb_array",
                         width=240, height=180)
    step_seconds = 1.0 / env.metadata["render_fps"]  # 8 physics steps of 1/240 s
    observation, info = env.reset(seed=0)
    frames = [env.render()]
    distance = 0.0
    for step in range(round(SECONDS / step_seconds)):
        action = targets_to_action(wave(info["time"], observation["joint_mask"]))
        observation, reward, terminated, truncated, info = env.step(action)
        distance += reward
        if step % FRAME_EVERY == FRAME_EVERY - 1:
            frames.append(env.render())
        if terminated or truncated:
            break
    env.close()
    gif = save_frames(frames, out / "walker.gif", fps=round(1 / (step_seconds * FRAME_EVERY)))
    print(f"walked {distance:.4f} m in {info['time']:.2f} s ({info['status']}); "
          f"{len(frames)} frames -> {gif}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/examples/gym"))
