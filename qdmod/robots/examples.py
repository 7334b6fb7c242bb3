"""Hand-built robots: references for tests, examples and the gymnasium environment."""

from __future__ import annotations

import numpy as np

from qdmod.robots.controller import WaveController
from qdmod.robots.morphology import Module, Morphology


def two_servo_walker() -> Morphology:
    """Two pitching servos, one at each end of the root, each with a Rect as a foot.

    Both wave at 2 rad/s with amplitude 0.5 and offset -0.5 (feet pressed down); the
    back one lags by 3/2 pi, so the pair crawls along the root's +X: about 0.68 m in
    the benchmark's 20 s on flat ground.
    """

    def leg(phase: float) -> Module:
        return Module("servo", rotation=1, controller=WaveController(0.5, 2.0, phase, -0.5),
                      children={"front": Module("rect")})

    return Morphology(Module("rect", children={"front": leg(0.0), "back": leg(1.5 * np.pi)}))
