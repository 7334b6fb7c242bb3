"""Where a robot starts: the nominal spawn pose, or one perturbed by a millimetre.

Evolved gaits are often chaotic: moving the start by a millimetre can change how far a
robot walks several-fold, and selection keeps the lucky samples. A *robust* evaluation
(``Locomotion(samples=k)``) therefore simulates each robot from ``k`` starts and records
the median; ``qdmod reevaluate`` and ``qdmod audit`` replay robots from fresh starts.

A :class:`Start` is a horizontal offset of the spawn point and a turn about the vertical
axis through it. :func:`jittered_starts` draws them deterministically from the genome
(its :func:`~qdmod.robots.encoding.canonical_hash`) and a *stream* name, so a replay of a
robot reproduces its starts exactly, on any machine, and two streams (the evaluation's
and a re-evaluation's) never share a start:

* each start lies exactly ``jitter`` metres from the nominal spawn point, in a uniformly
  drawn direction, with a heading drawn uniformly from ``[-heading_jitter,
  heading_jitter]`` radians;
* the evaluation stream's first start is the nominal one (so ``samples=1`` is the
  paper's protocol, and sample 0 of a robust evaluation is the paper's evaluation).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from qdmod.checks import check_int, check_non_negative
from qdmod.robots.encoding import canonical_hash
from qdmod.robots.morphology import Morphology

#: Distance (m) of a perturbed start from the nominal spawn point.
START_JITTER = 1e-3
#: Largest turn (rad) of a perturbed start's heading.
HEADING_JITTER = 1e-3
#: The stream of a task's own evaluations (its first start is the nominal one).
EVALUATION_STREAM = "evaluation"


@dataclass(frozen=True)
class Start:
    """A spawn pose relative to the terrain's nominal one.

    Attributes
    ----------
    dx, dy : float
        Horizontal offset of the spawn point (m).
    heading : float
        Turn about the vertical axis through the spawn point (rad, counter-clockwise).
    """

    dx: float = 0.0
    dy: float = 0.0
    heading: float = 0.0

    @property
    def shift(self) -> tuple[float, float]:
        """``(dx, dy)``."""
        return (self.dx, self.dy)

    @property
    def nominal(self) -> bool:
        """Whether this is the nominal start (no offset, no turn)."""
        return self.dx == 0.0 and self.dy == 0.0 and self.heading == 0.0


#: The terrain's own spawn pose.
NOMINAL = Start()


def _generator(morphology: Morphology, stream: str) -> np.random.Generator:
    """A generator seeded by the genome's canonical hash and the stream name."""
    digest = hashlib.sha256(f"{canonical_hash(morphology)}/{stream}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:16], "little"))


def jittered_starts(morphology: Morphology, count: int, jitter: float = START_JITTER,
                    heading_jitter: float = HEADING_JITTER,
                    stream: str = EVALUATION_STREAM) -> tuple[Start, ...]:
    """``count`` starts of ``morphology``, drawn from its genome and ``stream``.

    Parameters
    ----------
    morphology : Morphology
        The robot; equal genomes (the same :func:`canonical_hash`) get the same starts.
    count : int
        How many starts (>= 1).
    jitter : float
        Distance (m) of each perturbed start from the nominal spawn point (>= 0).
    heading_jitter : float
        Bound (rad) of each perturbed start's turn (>= 0).
    stream : str
        Which sequence: :data:`EVALUATION_STREAM` starts with the nominal start;
        any other name (a re-evaluation's) gives only perturbed starts, none of them
        shared with another stream.

    Returns
    -------
    tuple of Start
        Exactly ``count`` starts, the same on every call and every machine (the draws
        are NumPy's PCG64 and its float conversions, then ``math.cos``/``math.sin``).

    Raises
    ------
    TypeError, ValueError
        ``count`` not an integer >= 1, a jitter that is not a finite number >= 0.
    """
    count = check_int("samples", count, 1)
    jitter = check_non_negative("start_jitter (m)", jitter)
    heading_jitter = check_non_negative("heading_jitter (rad)", heading_jitter)
    nominal = stream == EVALUATION_STREAM
    drawn = count - 1 if nominal else count
    rng = _generator(morphology, stream)
    angles = rng.uniform(0.0, 2.0 * math.pi, drawn)
    turns = rng.uniform(-1.0, 1.0, drawn) * heading_jitter
    starts = [Start(jitter * math.cos(a), jitter * math.sin(a), float(t))
              for a, t in zip(angles.tolist(), turns.tolist(), strict=True)]
    return ((NOMINAL, *starts) if nominal else tuple(starts))
