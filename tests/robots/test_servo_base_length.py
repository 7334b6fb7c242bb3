"""The servo's base length: qdmod's end-to-end boxes, or the original framework's spacing.

``Physics.servo_base_length`` (the ablation ``original-spacing``) changes the body a
genome realises; None must leave every realisation, config and simulation as it was.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from qdmod.robots.examples import two_servo_walker
from qdmod.robots.geometry import realise
from qdmod.robots.modules import ORIGINAL_SERVO_BASE_LENGTH, SERVO_BASE_BOX, servo_base_box
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.physics import DEFAULT_PHYSICS, Physics
from qdmod.robots.simulation import World
from qdmod.robots.terrains import make_terrain


def rect_servo_rect() -> Morphology:
    """A root Rect, a servo on its front face, a Rect on the servo's front face."""
    return Morphology(Module("rect", children={
        "front": Module("servo", children={"front": Module("rect")})}))


def rect_centres(realisation) -> list[np.ndarray]:
    return [b.frame.position for m in realisation.modules for b in m.boxes
            if b.part == "rect"]


@pytest.mark.parametrize(("length", "spacing"), [(None, 0.177),
                                                 (ORIGINAL_SERVO_BASE_LENGTH, 0.143)])
def test_a_rect_through_a_servo_sits_at_the_spacing_of_the_base_length(
        length: float | None, spacing: float) -> None:
    first, second = rect_centres(realise(rect_servo_rect(), servo_base_length=length))
    assert np.linalg.norm(second - first) == pytest.approx(spacing, abs=1e-12)


def test_the_shortened_base_keeps_its_width_height_and_mass() -> None:
    short = servo_base_box(ORIGINAL_SERVO_BASE_LENGTH)
    assert short.half_extents[0] == pytest.approx(ORIGINAL_SERVO_BASE_LENGTH / 2)
    assert short.half_extents[1:] == SERVO_BASE_BOX.half_extents[1:]
    assert short.mass == SERVO_BASE_BOX.mass
    assert servo_base_box(None) is SERVO_BASE_BOX
    robot = realise(two_servo_walker(), servo_base_length=ORIGINAL_SERVO_BASE_LENGTH)
    default = realise(two_servo_walker())
    mass = [sum(b.mass for m in r.modules for b in m.boxes) for r in (robot, default)]
    assert mass[0] == pytest.approx(mass[1])


def test_none_realises_exactly_the_default_body() -> None:
    rng = np.random.default_rng(7)
    from qdmod.robots.operators import MorphologyRepresentation

    representation = MorphologyRepresentation()
    for _ in range(20):
        genome = representation.random_one(rng)
        a, b = realise(genome), realise(genome, servo_base_length=None)
        assert [tuple(box.frame.position) for m in a.modules for box in m.boxes] == \
               [tuple(box.frame.position) for m in b.modules for box in m.boxes]


def test_the_setting_is_checked_recorded_only_when_set_and_described() -> None:
    assert "servo_base_length" not in DEFAULT_PHYSICS.config()
    ablated = replace(DEFAULT_PHYSICS, servo_base_length=ORIGINAL_SERVO_BASE_LENGTH)
    assert ablated.config()["servo_base_length"] == ORIGINAL_SERVO_BASE_LENGTH
    assert Physics.from_config(ablated.config()) == ablated
    assert "servo base 0.021 m" in ablated.describe()
    assert "servo base" not in DEFAULT_PHYSICS.describe()
    for bad in (0.0, -0.02, float("nan"), 1.0, "0.021"):
        with pytest.raises(ValueError, match="servo_base_length must be a length"):
            Physics(servo_base_length=bad)  # type: ignore[arg-type]


def test_the_world_builds_the_body_of_its_physics() -> None:
    """The PyBullet foot of a Rect-servo-Rect sits at the physics' spacing."""
    terrain = make_terrain("flat")
    ablated = replace(DEFAULT_PHYSICS, servo_base_length=ORIGINAL_SERVO_BASE_LENGTH)
    distances = []
    for physics in (DEFAULT_PHYSICS, ablated):
        world = World(terrain, physics=physics)
        try:
            robot = world.add(rect_servo_rect())
            root = robot.root_pose()[0]
            # link 1, the servo's moving side with the foot Rect, has its frame at the
            # joint: the base's far face
            joint = robot.link_poses()[1, :3]
            distances.append(float(np.linalg.norm(joint - root)))
        finally:
            world.close()
    # root box centre to joint: half a Rect plus the base length
    assert distances[0] == pytest.approx(0.0305 + 0.055, abs=1e-4)
    assert distances[1] == pytest.approx(0.0305 + ORIGINAL_SERVO_BASE_LENGTH, abs=1e-4)
