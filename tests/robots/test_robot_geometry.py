"""Placement, overlap tests, links and mass properties of realised morphologies."""

from __future__ import annotations

import numpy as np
import pytest

from qdmod.robots.controller import WaveController
from qdmod.robots.geometry import (
    MAX_LINK_BOXES,
    OVERLAP_TOLERANCE,
    Frame,
    PlacedBox,
    boxes_overlap,
    mass_properties,
    matrix_to_quaternion,
    merge_boxes,
    realise,
)
from qdmod.robots.modules import (
    RECT_MASS,
    RECT_SIZE,
    SERVO_BASE_SIZE,
    SERVO_MOVING_SIZE,
    SERVO_PART_MASS,
)
from qdmod.robots.morphology import Module, Morphology

R = RECT_SIZE
BX = SERVO_BASE_SIZE[0]
MX, MY, _ = SERVO_MOVING_SIZE
H = R / 2  # height of every module centre resting on the ground


def tree(**children: Module) -> Morphology:
    """A root Rect with the given children by face."""
    return Morphology(Module("rect", children=dict(children)))


def box_centres(realisation) -> list[np.ndarray]:
    return [b.frame.position for b in realisation.boxes]


def test_lone_root_sits_on_the_ground_at_the_origin():
    r = realise(Morphology())
    assert r.counts == (1, 0)
    (box,) = r.boxes
    np.testing.assert_allclose(box.frame.position, [0, 0, H])
    np.testing.assert_array_equal(box.frame.rotation, np.eye(3))
    np.testing.assert_allclose(box.half_extents, [R / 2] * 3)
    assert len(r.links) == 1 and r.links[0].parent is None and r.joints == ()


def test_servo_on_front_is_placed_along_x():
    r = realise(tree(front=Module("servo")))
    assert r.counts == (1, 1)
    base, moving = r.modules[1].boxes
    np.testing.assert_allclose(base.frame.position, [R / 2 + BX / 2, 0, H])
    np.testing.assert_allclose(moving.frame.position, [R / 2 + BX + MX / 2, 0, H])
    np.testing.assert_allclose(base.half_extents, np.array(SERVO_BASE_SIZE) / 2)
    joint = r.modules[1].joint_frame
    np.testing.assert_allclose(joint.position, [R / 2 + BX, 0, H])
    np.testing.assert_array_equal(joint.rotation[:, 2], [0, 0, 1])  # joint axis: up


def test_rotated_servo_turns_its_joint_axis_and_faces():
    # One quarter turn about the connection axis (+X): the servo's +Z becomes -Y, its
    # "left" face (+Y) looks up and its "right" face looks down.
    servo = Module("servo", rotation=1, children={"left": Module("rect")})
    r = realise(tree(front=servo))
    joint = r.modules[1].joint_frame
    np.testing.assert_array_equal(joint.rotation, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    top = r.modules[2].boxes[0]
    np.testing.assert_allclose(top.frame.position, [R / 2 + BX + MX / 2, 0, H + MY / 2 + R / 2])
    np.testing.assert_array_equal(top.frame.rotation[:, 0], [0, 0, 1])  # child X: up


def test_child_on_top_leans_back_and_rotations_compose():
    # Rect on the root's top: X up, Z = parent's -X. Turned once about its X, its
    # "left" face looks along -X, so a Rect there sits behind it, one cube back.
    top = Module("rect", rotation=1, children={"left": Module("rect")})
    r = realise(tree(top=top))
    on_top, behind = r.modules[1].boxes[0], r.modules[2].boxes[0]
    np.testing.assert_allclose(on_top.frame.position, [0, 0, H + R])
    np.testing.assert_array_equal(on_top.frame.rotation,
                                  [[0, 0, -1], [0, 1, 0], [1, 0, 0]] @ np.array(
                                      [[1, 0, 0], [0, 0, -1], [0, 1, 0]]))
    np.testing.assert_allclose(behind.frame.position, [-R, 0, H + R])
    np.testing.assert_array_equal(behind.frame.rotation[:, 0], [-1, 0, 0])


def test_rect_chain_on_each_side_face():
    r = realise(tree(front=Module("rect"), left=Module("rect"), right=Module("rect"),
                     back=Module("rect")))
    centres = box_centres(r)
    np.testing.assert_allclose(centres, [[0, 0, H], [R, 0, H], [0, R, H], [0, -R, H],
                                         [-R, 0, H]], atol=1e-15)
    assert r.counts == (5, 0)


def ring() -> tuple[Morphology, Module]:
    """Four Rects curling round the root's front-left; the fourth lands on the root."""
    last = Module("rect")
    c = Module("rect", children={"left": last})
    b = Module("rect", children={"left": c})
    a = Module("rect", children={"left": b})
    return tree(front=a), last


def test_ring_curling_back_into_the_root_is_cut_where_it_overlaps():
    morphology, last = ring()
    r = realise(morphology)
    assert r.counts == (4, 0)
    assert r.unrealised == (last,)
    # The third Rect touches the root face to face: that is contact, not overlap.
    np.testing.assert_allclose(box_centres(r)[3], [0, R, H], atol=1e-15)


def test_module_below_the_ground_is_not_realised_with_its_subtree():
    below = Module("rect", children={"front": Module("rect")})
    servo = Module("servo", rotation=1, children={"right": below, "left": Module("rect")})
    r = realise(tree(front=servo))
    assert r.counts == (2, 1)
    assert len(r.unrealised) == 2 and r.unrealised[0] is below


def test_overlapping_servo_is_not_realised_and_its_joint_is_dropped():
    morphology, _last = ring()
    morphology.root.children["front"].children["left"].children["left"].children["left"] = (
        Module("servo", controller=WaveController(1.0)))
    r = realise(morphology)
    assert r.counts == (4, 0) and r.joints == () and len(r.links) == 1


def test_limits_on_depth_and_module_count():
    chain = Module("rect")
    for _ in range(5):
        chain = Module("rect", children={"front": chain})
    morphology = Morphology(chain)               # 6 Rects in a row: depth 5
    assert realise(morphology).counts == (5, 0)
    assert realise(morphology, max_modules=3).counts == (3, 0)
    assert realise(morphology, max_depth=5).counts == (6, 0)


def test_invalid_trees_raise():
    with pytest.raises(ValueError, match="root"):
        realise(Morphology(Module("servo")))
    with pytest.raises(ValueError, match="no free face 'top'"):
        realise(tree(front=Module("servo", children={"top": Module("rect")})))


def test_links_group_rigid_parts_and_follow_joint_order():
    s2 = Module("servo", controller=WaveController(0.5))
    s1 = Module("servo", controller=WaveController(0.2),
                children={"front": Module("rect", children={"front": s2})})
    s3 = Module("servo", controller=WaveController(0.9))
    r = realise(tree(front=Module("rect", children={"front": s1}), left=s3))
    # Walk order: root, front rect, s1, its rect, s2, then s3 on the root's left.
    assert [m.module for m in r.joints] == [s1, s2, s3]
    assert [link.parent for link in r.links] == [None, 0, 1, 0]
    assert [len(link.boxes) for link in r.links] == [4, 3, 1, 1]
    assert [b.part for b in r.links[0].boxes] == ["rect", "rect", "servo_base", "servo_base"]
    np.testing.assert_allclose(r.controllers[:, 0], [0.2, 0.5, 0.9])
    base_frame = r.links[0].frame
    np.testing.assert_allclose(base_frame.position, [-R / 2, 0, H])
    np.testing.assert_allclose(r.links[1].frame.position, [R / 2 + R + BX, 0, H])


def make_box(rotation, centre, half) -> PlacedBox:
    return PlacedBox(Frame(np.asarray(rotation, float), np.asarray(centre, float)),
                     np.asarray(half, float), 1.0, 0, "rect")


def reference_overlap(a: PlacedBox, b: PlacedBox, tol: float) -> bool:
    """Plain separating-axis test with explicit normalised axes."""
    ra, rb = a.frame.rotation, b.frame.rotation
    axes = [ra[:, i] for i in range(3)] + [rb[:, j] for j in range(3)]
    axes += [np.cross(ra[:, i], rb[:, j]) for i in range(3) for j in range(3)]
    d = b.frame.position - a.frame.position
    for axis in axes:
        n = np.linalg.norm(axis)
        if n < 1e-6:
            continue
        axis = axis / n
        reach = a.half_extents @ np.abs(axis @ ra) + b.half_extents @ np.abs(axis @ rb)
        if reach - abs(axis @ d) <= tol:
            return False
    return True


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_oriented_box_test_matches_a_plain_separating_axis_test():
    rng = np.random.default_rng(0)
    n_overlaps = 0
    for _ in range(300):
        a = make_box(random_rotation(rng), rng.normal(0, 0.05, 3), rng.uniform(0.01, 0.05, 3))
        others = [make_box(random_rotation(rng), rng.normal(0, 0.05, 3),
                           rng.uniform(0.01, 0.05, 3)) for _ in range(4)]
        expected = [reference_overlap(a, b, OVERLAP_TOLERANCE) for b in others]
        np.testing.assert_array_equal(boxes_overlap([a], others)[0], expected)
        n_overlaps += sum(expected)
    assert 100 < n_overlaps < 1100


def test_rotated_box_near_a_corner_uses_the_real_orientation():
    # A cube turned 45 degrees about Z and an upright cube placed diagonally from it:
    # their axis-aligned bounding boxes overlap at d < 0.0724, the boxes only at
    # d < 0.03 + 0.03 / sqrt(2) = 0.0512.
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    turned = make_box([[c, -s, 0], [s, c, 0], [0, 0, 1]], [0, 0, 0], [0.03] * 3)
    apart = make_box(np.eye(3), [0.06, 0.06, 0], [0.03] * 3)
    into = make_box(np.eye(3), [0.048, 0.048, 0], [0.03] * 3)
    np.testing.assert_array_equal(boxes_overlap([turned], [apart, into]), [[False, True]])


def test_touching_within_tolerance_is_not_overlap():
    a = make_box(np.eye(3), [0, 0, 0], [0.03] * 3)
    touching = make_box(np.eye(3), [0.06 - OVERLAP_TOLERANCE / 2, 0, 0], [0.03] * 3)
    inside = make_box(np.eye(3), [0.06 - 2 * OVERLAP_TOLERANCE, 0, 0], [0.03] * 3)
    np.testing.assert_array_equal(boxes_overlap([a], [touching, inside]), [[False, True]])


def test_merge_keeps_the_union_with_fewer_boxes():
    r = realise(tree(front=Module("rect", children={"front": Module("rect")}),
                     left=Module("rect")))
    merged = merge_boxes(r.links[0].local_boxes())
    assert len(merged) == 2                      # a row of three, and the one on the left
    volume = sum(np.prod(np.subtract(hi, lo) * 1e-9) for lo, hi in merged)
    assert volume == pytest.approx(4 * R**3)


def test_twenty_rect_links_fit_the_compound_shape_limit():
    rng = np.random.default_rng(3)
    for _ in range(30):
        morphology = Morphology()
        for _ in range(19):
            sites = morphology.sites()
            site = sites[rng.integers(len(sites))]
            site.parent.children[site.face] = Module("rect", int(rng.integers(4)))
        r = realise(morphology)
        assert all(len(link.collision_boxes()) <= MAX_LINK_BOXES for link in r.links)


def test_mass_properties_of_one_and_two_boxes():
    half = np.array([0.01, 0.02, 0.03])
    mass, com, inertia = mass_properties([(Frame.translation([1, 2, 3]), half, 2.0)])
    assert mass == 2.0
    np.testing.assert_allclose(com, [1, 2, 3])
    size2 = (2 * half) ** 2
    np.testing.assert_allclose(np.diag(inertia), 2.0 / 12 * (size2.sum() - size2))
    cube = np.array([0.5, 0.5, 0.5])
    two = [(Frame.translation([-1, 0, 0]), cube, 1.0), (Frame.translation([1, 0, 0]), cube, 1.0)]
    mass, com, inertia = mass_properties(two)
    own = 1.0 / 12 * 2                           # each unit cube about its centre
    np.testing.assert_allclose(com, 0, atol=1e-15)
    np.testing.assert_allclose(inertia, np.diag([2 * own, 2 * own + 2, 2 * own + 2]))


def test_module_masses_add_up():
    r = realise(tree(front=Module("servo"), left=Module("rect")))
    total = sum(mass_properties(link.local_boxes())[0] for link in r.links)
    assert total == pytest.approx(2 * RECT_MASS + 2 * SERVO_PART_MASS)


def test_quaternions_of_quarter_turns():
    turn_z = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(matrix_to_quaternion(turn_z), [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    flip = np.diag([1.0, -1, -1])
    np.testing.assert_allclose(matrix_to_quaternion(flip), [1, 0, 0, 0], atol=1e-15)
