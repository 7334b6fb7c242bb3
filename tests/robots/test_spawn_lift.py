"""A robot spawned over a terrain box rising above the spawn surface rests on it, not in it."""

from __future__ import annotations

import numpy as np
import pytest

from qdmod.individuals import object_array
from qdmod.robots.builder import world_boxes
from qdmod.robots.geometry import realise
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.morphology import Morphology
from qdmod.robots.operators import MorphologyRepresentation
from qdmod.robots.terrains import SPAWN_CLEARANCE, make_terrain

RIPPLE_NEAR = {"first_radius": 0.065, "spacing": 0.043333, "segment_length": 0.010833}


def _lowest_over(terrain, realisation) -> float:
    centres, rotations, halves = world_boxes(realisation, terrain.spawn_offset())
    return float(np.min(centres[:, 2] - np.sum(halves * np.abs(rotations[:, 2, :]), axis=1)))


def test_flat_ground_raises_nobody() -> None:
    terrain = make_terrain("flat")
    rng = np.random.default_rng(0)
    assert not terrain.rises_above_spawn
    for _ in range(5):
        robot = realise(MorphologyRepresentation().random_one(rng))
        assert terrain.spawn_lift(*world_boxes(robot, terrain.spawn_offset())) == 0.0


def test_a_lone_root_between_the_rings_is_not_raised() -> None:
    terrain = make_terrain("ripple", **RIPPLE_NEAR)
    root = realise(Morphology())  # 6.1 cm cube, inner side of the first ring 5 cm away
    assert terrain.spawn_lift(*world_boxes(root, terrain.spawn_offset())) == 0.0
    far = make_terrain("ripple")
    assert far.spawn_lift(*world_boxes(root, far.spawn_offset())) == 0.0


def test_a_robot_over_a_ring_is_raised_to_rest_on_it_exactly() -> None:
    terrain = make_terrain("ripple", **RIPPLE_NEAR)
    rng = np.random.default_rng(3)
    representation = MorphologyRepresentation()
    raised = 0
    for _ in range(20):
        robot = realise(representation.random_one(rng))
        lift = terrain.spawn_lift(*world_boxes(robot, terrain.spawn_offset()))
        assert lift == 0.0 or lift >= SPAWN_CLEARANCE
        if lift:
            raised += 1
            top = max(terrain.height(i) for i in range(terrain.rings))
            assert lift <= top + SPAWN_CLEARANCE + 1e-12
            # raised by 0.1 mm less, it would sink 0.1 mm into a ring: the lift is the least
            lower = terrain.spawn_lift(*_shifted(robot, terrain,
                                                 lift - SPAWN_CLEARANCE - 1e-4))
            assert lower == pytest.approx(1e-4 + SPAWN_CLEARANCE, abs=1e-9)
    assert raised >= 10  # most robots reach over the near first ring


def _shifted(robot, terrain, dz: float):
    centres, rotations, halves = world_boxes(robot, terrain.spawn_offset())
    return centres + np.array([0.0, 0.0, dz]), rotations, halves


@pytest.mark.parametrize("kind, params", [
    ("ripple", RIPPLE_NEAR),
    ("wall", {"platform_half_size": 0.05, "ditch_width": 0.02, "wall_distance": 0.1,
              "wall_thickness": 0.04}),
])
def test_robots_near_a_feature_simulate_instead_of_starting_inside_it(kind, params) -> None:
    task = Locomotion(kind, sim_seconds=0.5, warmup_seconds=0.5, terrain_params=params)
    rng = np.random.default_rng(4)
    robots = object_array([task.representation.random_one(rng) for _ in range(8)])
    result = task.evaluate(robots)
    assert list(result.status) == ["ok"] * 8, result.errors
