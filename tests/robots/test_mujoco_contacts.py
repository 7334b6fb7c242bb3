"""MuJoCo contact settings reach the model, and the ground contact is read right."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from qdmod.robots.audit import still
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS, MujocoPhysics
from qdmod.robots.mujoco_world import MujocoRobot, MujocoWorld, simulate


def test_torsional_and_rolling_friction_reach_every_geom() -> None:
    physics = replace(DEFAULT_MUJOCO_PHYSICS, condim=6, torsional_friction=0.01,
                      rolling_friction=0.001)
    robot = MujocoWorld("flat", physics=physics).add(two_servo_walker())
    friction = np.asarray(robot.model.geom_friction)
    assert np.array_equal(friction, np.tile([physics.friction, 0.01, 0.001],
                                            (len(friction), 1)))
    assert set(np.asarray(robot.model.geom_condim)) == {6}
    assert MujocoPhysics.from_config(physics.config()) == physics
    assert "condim 6, torsional 0.01, rolling 0.001" in physics.describe()
    with pytest.raises(ValueError, match="rolling_friction"):
        MujocoPhysics(rolling_friction=-1.0)


def test_the_defaults_write_mujocos_own_torsional_and_rolling_friction() -> None:
    robot = MujocoWorld("flat").add(two_servo_walker())
    assert np.asarray(robot.model.geom_friction)[:, 1:].tolist() == \
        [[0.005, 0.0001]] * robot.model.ngeom


def test_terrain_penetration_is_the_deepest_robot_ground_contact() -> None:
    """Read against the contacts themselves, every step of a still robot's rest."""
    world = MujocoWorld("flat")
    seen = []

    def compare(robot: MujocoRobot, k: int) -> None:
        data = robot.data
        ground = [-float(data.contact.dist[c]) for c in range(data.ncon)
                  if robot._robot_geom[data.contact.geom[c][0]]
                  != robot._robot_geom[data.contact.geom[c][1]]]
        expected = max([0.0, *ground])
        assert robot.terrain_penetration() == expected
        seen.append(expected)

    simulate(world, still(two_servo_walker()), 1.0, 0.5, on_step=compare)
    assert max(seen) > 0  # the robot rests on the ground: some contact is read
