"""Which boxes go in which PyBullet link, and which link pairs collide."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from benchmarks.random_robots import random_tree, realised_robot
from qdmod.robots.collision import (
    HINGE,
    LEGACY_LINKS,
    PRUNE_MARGIN,
    SERVO_BASE,
    plan,
    reachable,
)
from qdmod.robots.controller import WaveController
from qdmod.robots.geometry import Frame, boxes_overlap, realise
from qdmod.robots.modules import RECT_SIZE, SERVO
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.separation import rotation_z, separation
from qdmod.robots.simulation import World


def random_boxes(rng: np.random.Generator, n: int):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    rot = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
    return rng.uniform(-0.1, 0.1, (n, 3)), rot, rng.uniform(0.01, 0.06, (n, 3))


def test_separation_agrees_with_the_realisation_overlap_test() -> None:
    from qdmod.robots.geometry import PlacedBox

    rng = np.random.default_rng(1)
    ca, ra, ha = random_boxes(rng, 400)
    cb, rb, hb = random_boxes(rng, 400)
    gap = separation(ca, ra, ha, cb, rb, hb)
    overlap = np.array([
        boxes_overlap([PlacedBox(Frame(ra[i], ca[i]), ha[i], 1.0, 0, "rect")],
                      [PlacedBox(Frame(rb[i], cb[i]), hb[i], 1.0, 1, "rect")], 0.0)[0, 0]
        for i in range(400)])
    assert 50 < overlap.sum() < 350
    decided = np.abs(gap) > 1e-9
    assert np.array_equal(gap[decided] < 0, overlap[decided])


def test_separation_is_the_gap_or_the_penetration_depth_of_aligned_boxes() -> None:
    eye = np.eye(3)
    half = np.array([0.5, 0.5, 0.5])
    for offset, expected in (((1.3, 0, 0), 0.3), ((0.9, 0.2, 0), -0.1), ((0, 0, 0), -1.0),
                             ((1.0, 1.0, 0), 0.0)):
        assert separation(np.zeros(3), eye, half, np.array(offset), eye, half) == \
            pytest.approx(expected, abs=1e-9)
    # Rotated by 45 degrees about Z, a unit cube reaches sqrt(2)/2 along X.
    turned = rotation_z(np.array([np.pi / 4]))[0]
    assert separation(np.zeros(3), eye, half, np.array([1.5, 0, 0]), turned, half) == \
        pytest.approx(1.0 - np.sqrt(2) / 2)


def swinger(face: str) -> Morphology:
    return Morphology(Module("rect", children={"front": Module(
        "servo", 0, WaveController(1.0), {face: Module("rect")})}))


def test_a_rect_on_the_moving_side_face_reaches_the_root_but_not_across_the_front() -> None:
    for face, reaches_root in (("left", True), ("front", False)):
        r = realise(swinger(face))
        servo = r.modules[1]
        to_joint = servo.joint_frame.inverse()
        root, base = r.modules[0].boxes[0], servo.boxes[0]
        child = r.modules[2].boxes[0]
        hit = reachable([root, base], [servo.boxes[1], child], to_joint)
        # The servo's own halves always touch; the moving box never reaches the root.
        assert hit[1, 0] and not hit[0, 0]
        assert hit[0, 1] == reaches_root
        assert hit[1, 1] == (face == "left")       # a side-face child sweeps into the base


def test_a_sweep_with_no_room_to_move_is_exact_at_the_margin() -> None:
    # Two servos: the second's moving box can never reach the first's base box, 5.5 cm
    # behind its hinge plus a servo length; the test errs towards "reachable" only by the
    # distance a box moves between two sampled angles.
    chain = Morphology(Module("rect", children={"front": Module(
        "servo", 0, None, {"front": Module("servo", 0)})}))
    r = realise(chain)
    first, second = r.modules[1], r.modules[2]
    assert not reachable([first.boxes[0]], [second.boxes[1]],
                         second.joint_frame.inverse())[0, 0]
    assert PRUNE_MARGIN >= 0.02      # Bullet's contact breaking threshold


@pytest.mark.parametrize("seed", range(12))
def test_plans_put_every_box_in_one_piece_and_never_filter_a_pair_that_can_touch(seed) -> None:
    rng = np.random.default_rng(seed)
    r = realise(random_tree(rng, int(rng.integers(4, 21))))
    layout = plan(r)
    boxes = [b for piece in layout.pieces for b in piece.boxes]
    assert sorted(map(id, boxes)) == sorted(id(b) for b in r.boxes)
    for piece in layout.pieces:
        assert all(b in r.links[piece.group].boxes for b in piece.boxes)
        if piece.index:
            parent = layout.pieces[piece.parent]
            assert parent.index < piece.index
            assert piece.revolute == (piece.role == HINGE)
            assert parent.group == (r.links[piece.group].parent if piece.revolute
                                    else piece.group)
    assert [layout.pieces[i].group for i in layout.group_pieces] == list(range(len(r.links)))
    disabled = set(layout.disabled)
    for a, b in disabled:           # no pair that can touch and is not by construction
        pa, pb = layout.pieces[a], layout.pieces[b]
        if pa.group == pb.group:
            continue
        inner, outer = (pa, pb) if r.links[pb.group].parent == pa.group else (pb, pa)
        assert r.links[outer.group].parent == inner.group, "only pairs across one joint"
        servo = r.modules[r.links[outer.group].servo]
        hit = reachable(inner.boxes, outer.boxes, servo.joint_frame.inverse())
        by_construction = {(id(servo.boxes[0]), id(servo.boxes[1]))} | {
            (id(servo.boxes[0]), id(m.boxes[0])) for m in r.modules if m.parent == servo.index}
        for i, j in np.argwhere(hit):
            assert (id(inner.boxes[i]), id(outer.boxes[j])) in by_construction
    for servo in (m for m in r.modules if m.kind == SERVO):   # its halves never collide
        base = next(q for q in layout.pieces if servo.boxes[0] in q.boxes)
        moving = next(q for q in layout.pieces if servo.boxes[1] in q.boxes)
        assert (min(base.index, moving.index), max(base.index, moving.index)) in disabled
        assert base.role in (SERVO_BASE, "base", "rest", HINGE)


def test_the_legacy_plan_is_one_link_per_rigid_group() -> None:
    r = realise(random_tree(np.random.default_rng(3), 12))
    layout = plan(r, LEGACY_LINKS)
    assert [q.boxes for q in layout.pieces] == [g.boxes for g in r.links]
    assert layout.disabled == () and layout.group_pieces == tuple(range(len(r.links)))
    with pytest.raises(ValueError, match="unknown self-collision mode 'none'"):
        plan(r, "none")


def test_a_removed_robots_filter_pairs_do_not_reach_the_next_robot_with_its_id() -> None:
    # The second robot folds its tip back onto the base: PyBullet link -1 against the
    # second servo's hinge must collide. A first robot with that very link pair disabled
    # is built and removed before it, under the same body id.
    folder = Morphology(Module("rect", children={"left": Module("rect"), "front": Module(
        "servo", 0, None, {"front": Module("servo", 0, None, {"front": Module("rect")})})}))
    hinge = plan(realise(folder)).group_pieces[2] - 1
    rng = np.random.default_rng(0)
    first = next(m for m in (realised_robot(rng, 12, 6) for _ in range(200))
                 if (0, hinge + 1) in plan(realise(m)).disabled)
    with World("flat") as world:
        gone = world.add(first)
        body = gone.body
        gone.remove()
        robot = world.add(folder)
        for _ in range(480):
            robot.set_targets([1.57, 1.57])
            robot.step()
        links = {(c[3], c[4]) for c in p.getContactPoints(robot.body, robot.body,
                                                          physicsClientId=world.client)}
        assert robot.body == body and ((-1, hinge) in links or (hinge, -1) in links)
        robot.remove()


def test_robots_realise_the_counts_their_benchmark_case_names() -> None:
    rng = np.random.default_rng(7)
    for modules, servos in ((2, 1), (10, 5), (20, 10)):
        r = realise(realised_robot(rng, modules, servos))
        assert not r.unrealised and r.counts == (modules - servos, servos)
    assert RECT_SIZE == 0.061
