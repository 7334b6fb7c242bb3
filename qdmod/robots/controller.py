"""The servo's wave controller: theta(t) = A sin(w t + phi) + o, clipped to the joint limit."""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass

import numpy as np

from qdmod.robots.modules import JOINT_LIMIT

#: Parameter names, in the order of :meth:`WaveController.as_array`.
PARAMETERS = ("amplitude", "frequency", "phase", "offset")
#: Inclusive bounds of each parameter (the paper's Table of controller parameters).
BOUNDS: dict[str, tuple[float, float]] = {
    "amplitude": (-1.57, 1.57),
    "frequency": (0.2, 2.0),
    "phase": (-2 * np.pi, 2 * np.pi),
    "offset": (-1.57, 1.57),
}
LOWER = np.array([BOUNDS[p][0] for p in PARAMETERS])
UPPER = np.array([BOUNDS[p][1] for p in PARAMETERS])


@dataclass(frozen=True)
class WaveController:
    """A decentralised sine-wave pattern generator for one servo.

    ``theta(t) = amplitude * sin(frequency * t + phase) + offset``, clipped to
    ``[-1.57, 1.57]``; ``t`` in seconds since the controller started and ``frequency``
    in radians per second. Values outside :data:`BOUNDS` or not finite are rejected.
    """

    amplitude: float = 0.0
    frequency: float = 1.0
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        """Checks that every parameter is a finite number in :data:`BOUNDS`; stores floats."""
        for name, value in zip(PARAMETERS, astuple(self), strict=True):
            lo, hi = BOUNDS[name]
            if isinstance(value, bool) or not isinstance(
                    value, int | float | np.floating | np.integer):
                raise ValueError(f"controller {name} must be a number, got {value!r}")
            if isinstance(value, int) and not -2**53 <= value <= 2**53:
                # too large for numpy (and for a float, past 1e308): out of bounds anyway
                raise ValueError(f"controller {name} = an integer of {value.bit_length()} "
                                 f"bits is outside [{lo}, {hi}]")
            if not np.isfinite(value):
                raise ValueError(f"controller {name} is {value}, must be finite")
            if not lo <= value <= hi:
                raise ValueError(f"controller {name} = {value} is outside [{lo}, {hi}]")
            object.__setattr__(self, name, float(value))

    @classmethod
    def from_array(cls, values: np.ndarray) -> WaveController:
        """From ``(amplitude, frequency, phase, offset)``."""
        return cls(*(float(v) for v in values))

    def as_array(self) -> np.ndarray:
        """``(4,)`` float64: amplitude, frequency, phase, offset."""
        return np.array(astuple(self), dtype=np.float64)

    def target(self, t: float | np.ndarray) -> float | np.ndarray:
        """The joint target at time ``t`` (s), clipped to the joint limit."""
        raw = self.amplitude * np.sin(self.frequency * t + self.phase) + self.offset
        return np.clip(raw, -JOINT_LIMIT, JOINT_LIMIT)


def targets(parameters: np.ndarray, t: float | np.ndarray) -> np.ndarray:
    """Joint targets of many controllers at once.

    Parameters
    ----------
    parameters : numpy.ndarray
        ``(n, 4)`` rows of amplitude, frequency, phase, offset.
    t : float
        Seconds since the controllers started.

    The sines are the C library's (``math.sin``), not NumPy's: NumPy computes float64
    sines with other code on AVX-512 CPUs (SVML), whose last bits differ, and a chaotic
    robot would then walk differently from one CPU to another. Where NumPy uses the C
    library too (AVX2 CPUs), the values are the same bits.
    """
    a, w, phi, o = parameters.T
    angle = np.asarray(w * t + phi, dtype=np.float64)
    sine = np.fromiter(map(math.sin, angle.ravel().tolist()), np.float64, angle.size)
    targets: np.ndarray = np.clip(a * sine.reshape(angle.shape) + o, -JOINT_LIMIT, JOINT_LIMIT)
    return targets
