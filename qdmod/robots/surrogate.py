"""A cheap stand-in for the robot task, to study the search and the genealogy analysis.

It makes such studies affordable at the paper's budget; it is never a stand-in for the
physics in a reported result.

:class:`SurrogateLocomotion` has the genome, the operators, the realisation, the
descriptors and the reachable cells of :class:`~qdmod.robots.locomotion.Locomotion`; only
the fitness differs: a deterministic formula of the realised morphology and its
controllers instead of a PyBullet simulation, about a millisecond per robot (the
realisation), so a 100 000-evaluation run takes minutes.

The formula, per realised servo ``j`` with controller amplitude ``A``, frequency ``w``
(rad/s), phase ``phi`` and offset ``o``:

* **swing** ``s = min(|A|, 1.57 - |o|)``: the joint saturates at its limit (a plateau
  in the amplitude), and ``|A| * w`` is capped at the servo's 6.2 rad/s;
* **lever** ``r``: the distance from the joint to the centre of mass of everything it
  moves, times that mass (kg m): a servo at the tip of a limb moves little;
* **axis** ``h = 1 - 0.7 |a_z|`` for the joint axis ``a``: a horizontal axis lifts and
  pushes, a vertical one shuffles;
* **ground** ``g``: 1 when a box the joint moves is centred within 3 cm of the height
  of the robot's lowest box centre at rest, else 0.2 (a limb in the air pushes little);
* **resonance** ``R(w) = 1 / (1 + ((w - w0) / 0.35)^2) + 0.25`` around the body's
  frequency ``w0 = 1.2 / sqrt(total mass in kg)``, a rugged landscape in the frequency.

Each servo pushes with ``T_j = s r h g R`` along ``d_j``, the horizontal direction
perpendicular to its axis (the root's X for a vertical axis). Servos combine by their
phases where their frequencies agree (``K_ij = exp(-((w_i - w_j) / 0.15)^2)``): the
speed is ``sqrt(sum_ij T_i T_j (d_i . d_j) cos(phi_i - phi_j) K_ij)``, so a servo's best
controller depends on the others and on where the morphology puts them (epistasis). The
fitness, in metres over ``sim_seconds``, is ``0.25 * speed * sim_seconds``, rounded down
to whole millimetres (plateaus, like the real task's noise floor); a robot without
servos scores 0.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qdmod.robots.geometry import Realisation, realise
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.morphology import Morphology
from qdmod.robots.simulation import SimulationResult
from qdmod.robots.starts import NOMINAL, Start
from qdmod.task import REPLAYABLE

#: Joint limit (rad) and speed cap (rad/s) of the servo, as in the real task.
JOINT_LIMIT = 1.57
MAX_SPEED = 6.2
#: Resonance width and floor, frequency coupling width (rad/s), ground reach (m).
RESONANCE_WIDTH = 0.35
RESONANCE_FLOOR = 0.25
COUPLING_WIDTH = 0.15
GROUND_REACH = 0.03
#: Push of a limb that does not reach the ground, relative to one that does.
AIRBORNE = 0.2
#: Metres per (speed unit x second).
SCALE = 0.25


def _subtree_links(realisation: Realisation) -> list[list[int]]:
    """For each link, the links it carries (itself and its descendants)."""
    children: dict[int, list[int]] = {}
    for link in realisation.links[1:]:
        assert link.parent is not None  # only the base has no parent
        children.setdefault(link.parent, []).append(link.index)
    out = []
    for link in realisation.links:
        stack, found = [link.index], []
        while stack:
            i = stack.pop()
            found.append(i)
            stack.extend(children.get(i, []))
        out.append(found)
    return out


def surrogate_fitness(realisation: Realisation, sim_seconds: float = 20.0) -> float:
    """The surrogate fitness (m) of a realised robot (module docstring)."""
    joints = realisation.joints
    if not joints:
        return 0.0
    boxes = [(b.frame.position, b.mass) for b in realisation.boxes]
    total_mass = sum(m for _, m in boxes)
    lowest = min(p[2] for p, _ in boxes)
    w0 = 1.2 / math.sqrt(total_mass)
    carried = _subtree_links(realisation)
    link_boxes = {link.index: link.boxes for link in realisation.links}
    controllers = realisation.controllers
    thrust = np.zeros(len(joints))
    direction = np.zeros((len(joints), 2))
    for j, servo in enumerate(joints):
        amplitude, frequency, _, offset = controllers[j]
        swing = max(0.0, min(abs(amplitude), JOINT_LIMIT - abs(offset)))
        if swing * frequency > MAX_SPEED:
            swing = MAX_SPEED / frequency
        assert servo.moving_link is not None and servo.joint_frame is not None  # a servo's
        moved = [b for i in carried[servo.moving_link] for b in link_boxes[i]]
        mass = sum(b.mass for b in moved)
        centre = sum(b.mass * b.frame.position for b in moved) / mass
        axis = servo.joint_frame.rotation[:, 2]
        origin = servo.joint_frame.position
        arm = centre - origin
        lever = float(np.linalg.norm(arm - (arm @ axis) * axis)) * mass
        upright = abs(float(axis[2]))
        reaches = min(b.frame.position[2] for b in moved) - lowest <= GROUND_REACH
        resonance = 1.0 / (1.0 + ((frequency - w0) / RESONANCE_WIDTH) ** 2) + RESONANCE_FLOOR
        thrust[j] = (swing * lever * (1.0 - 0.7 * upright) * (1.0 if reaches else AIRBORNE)
                     * resonance)
        across = np.array([-axis[1], axis[0]])
        norm = float(np.linalg.norm(across))
        direction[j] = across / norm if norm > 1e-9 else (1.0, 0.0)
    frequency, phase = controllers[:, 1], controllers[:, 2]
    coupling = np.exp(-((frequency[:, None] - frequency[None, :]) / COUPLING_WIDTH) ** 2)
    alignment = direction @ direction.T
    interference = np.cos(phase[:, None] - phase[None, :])
    power = float(thrust @ (alignment * interference * coupling) @ thrust)
    speed = math.sqrt(max(power, 0.0))
    return math.floor(1000.0 * SCALE * speed * sim_seconds) / 1000.0


class SurrogateLocomotion(Locomotion):
    """The robot task with a cheap formula for its fitness (module docstring).

    The same genome, operators, realisation, descriptors and reachable cells as
    :class:`~qdmod.robots.locomotion.Locomotion`, and its parameters (``terrain`` and
    ``physics`` are recorded but do not change the formula). It exists to study the
    search and the genealogy at the paper's budget and to test the pipeline; a report
    made with it says so.
    """

    name = "surrogate-locomotion"
    #: Its robots can be pictured and replayed under physics; its fitness is a
    #: formula, so there is nothing to audit.
    capabilities = frozenset({REPLAYABLE})
    fitness_unit = ""
    fitness_description = "the surrogate formula, not a distance"

    def simulate(self, genome: Morphology, record_every: int | None = None,
                 start: Start = NOMINAL) -> SimulationResult:
        """The surrogate "evaluation": realise, then the formula (no physics).

        The formula knows no start: every ``start`` gives the same value.
        """
        realisation = realise(genome, self.representation.max_modules,
                              self.representation.max_depth)
        fitness = surrogate_fitness(realisation, self.sim_seconds)
        return SimulationResult(fitness, realisation.counts, "ok", None,
                                {"realised_modules": len(realisation.modules),
                                 "unrealised_modules": len(realisation.unrealised)})

    def config(self) -> dict[str, Any]:
        """As :meth:`Locomotion.config`, named ``surrogate-locomotion``."""
        return {**super().config(), "name": self.name}

    def __repr__(self) -> str:
        """The task as ``SurrogateLocomotion(sim_seconds=...)``."""
        return f"SurrogateLocomotion(sim_seconds={self.sim_seconds})"
