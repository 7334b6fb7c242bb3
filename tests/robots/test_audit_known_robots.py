"""The audit on robots whose verdict is known: an audit that trusts everything fails here.

qdmod 0.1's gliders (they slide with their joints held still) and the swinger (a module
swung through the root) under qdmod 0.1's physics are exploits; evolved elites of
today's physics whose fitness is chaotic are recorded in
``tests/robots/data/audit_robots.json`` with the evaluation they were found at; the
two-servo walker of :mod:`qdmod.robots.examples` walks.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from qdmod.robots.audit import audit_robot
from qdmod.robots.controller import WaveController
from qdmod.robots.encoding import from_json
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.physics import DEFAULT_PHYSICS, LEGACY_PHYSICS

DATA = Path(__file__).parent / "data"
LEGACY_ELITES = json.loads((DATA / "legacy_elites.json").read_text())
KNOWN = json.loads((DATA / "audit_robots.json").read_text())


def swinger() -> Morphology:
    """A Rect on a yawing servo's moving left face, swung into the root."""
    return Morphology(Module("rect", children={"front": Module(
        "servo", 0, WaveController(1.57, 2.0, 0.0, 0.0), {"left": Module("rect")})}))


def test_a_qdmod_0_1_glider_is_an_exploit() -> None:
    glider = from_json(json.dumps(LEGACY_ELITES["robots"][0]["genome"]))
    audit = audit_robot(glider, LEGACY_PHYSICS, sim_seconds=LEGACY_ELITES["sim_seconds"],
                        warmup_seconds=LEGACY_ELITES["warmup_seconds"])
    assert audit.verdict == "exploit" and not audit.trusted
    assert not audit.passed["still"] and audit.still_fitness > 1.0   # metres, held still
    assert "still failed" in audit.reasons


def test_the_swinger_under_qdmod_0_1_physics_is_an_exploit() -> None:
    audit = audit_robot(swinger(), LEGACY_PHYSICS, sim_seconds=4.0, warmup_seconds=1.0)
    assert audit.verdict == "exploit"
    assert not audit.passed["interpenetration"] and audit.penetration > 0.02


@pytest.mark.parametrize("name", sorted(KNOWN["robots"]))
def test_known_robots_get_their_verdict(name: str) -> None:
    robot = KNOWN["robots"][name]
    audit = audit_robot(from_json(json.dumps(robot["genome"])), DEFAULT_PHYSICS,
                        sim_seconds=KNOWN["sim_seconds"],
                        warmup_seconds=KNOWN["warmup_seconds"],
                        recorded=float.fromhex(robot["recorded"]))
    assert audit.verdict == robot["verdict"], audit.row()


def test_a_steady_walker_walks() -> None:
    audit = audit_robot(two_servo_walker(), DEFAULT_PHYSICS)
    assert audit.verdict == "walks" and audit.trusted, audit.row()
    assert audit.spread < 0.05 and audit.median_fitness > 0.5      # metres
