"""Which boxes of a robot go in which PyBullet link, and which link pairs never collide.

A realised robot is a tree of rigid groups (:class:`~qdmod.robots.geometry.Link`: the
base and one group per servo's moving side). PyBullet filters collisions per pair of
*links*, never per box of a compound shape, so the groups are cut into *pieces*, one
PyBullet link each, joined by fixed joints inside a group and by the servo's revolute
joint between groups. Every pair of modules must collide except the pairs in contact
by construction:

* the two halves of a servo at its hinge: its base box (rigid with the parent) and its
  moving box, which sweeps into the base box as soon as the joint turns;
* a servo and the modules mounted on its moving part: its base box and the first box
  of each such child (a child on the moving part's left or right face sits against the
  wider base box and sweeps into it as the joint turns; one on the front face never
  reaches it).

:func:`plan` gives every pair of boxes in different rigid groups a status: *excluded*
(in contact by construction), *reachable* (may touch) or *apart* (never comes within
:data:`PRUNE_MARGIN`: boxes on the two sides of one joint, by a sampled sweep over the
joint's range, :func:`reachable`; boxes further apart in the tree are taken as
reachable). Then it merges the boxes of each rigid group greedily into as few pieces
as possible, keeping every pair of pieces either free of excluded box pairs or free of
reachable ones, and disables, with explicit link pairs, exactly:

* the pairs of pieces of one rigid group (they never move relative to each other);
* the pairs of pieces with no reachable box pair: those in contact by construction
  (:attr:`CollisionPlan.by_construction`) and those that can never touch. Bullet makes
  no contact point between pieces that never come within its contact breaking
  threshold, so disabling them changes no result; it only spares collision detection.

The legacy mode (:data:`LEGACY_LINKS`, qdmod 0.1) is one piece per rigid group with
PyBullet's ``URDF_USE_SELF_COLLISION``, which skips every link's collisions with its
parent link: everything on a servo's moving side then passes through everything on the
side it is mounted on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import cast

import numpy as np

from qdmod.optional import require
from qdmod.robots.geometry import Frame, PlacedBox, Realisation
from qdmod.robots.modules import JOINT_LIMIT, SERVO
from qdmod.robots.separation import rotation_z, separation
from qdmod.robots.small_linalg import matmul3, matvec3

#: Self-collision modes. Every pair of modules collides except those in contact by
#: construction (see the module docstring).
MODULE_PAIRS = "module-pairs"
#: One link per rigid group; a link never collides with its parent link (qdmod 0.1).
LEGACY_LINKS = "legacy-links"
SELF_COLLISION_MODES = (MODULE_PAIRS, LEGACY_LINKS)

#: Piece roles: the piece holding the root (the multibody's base), the piece a servo
#: joint turns (holding the servo's moving box), a piece of only servo base boxes, any
#: other piece of a group, and a whole rigid group (legacy mode).
BASE, HINGE, SERVO_BASE, REST, GROUP = "base", "hinge", "servo-base", "rest", "group"

#: Distance (m) within which two pieces may touch: Bullet makes contact points only
#: closer than its contact breaking threshold (0.02 m), so pieces that never come
#: this close can be pruned without changing the physics.
PRUNE_MARGIN = 0.02
#: Angle range (rad) swept for pruning: the joint limit plus an allowance for
#: overshoot under load (the audit tolerates 0.02 rad).
SWEEP_LIMIT = JOINT_LIMIT + 0.05
#: Sweep step (rad): a point at radius r moves at most r * SWEEP_STEP between two
#: samples, which is added to the margin.
SWEEP_STEP = 0.01
#: The first, coarse sweep's step (rad); it decides most pairs (see :func:`reachable`).
COARSE_STEP = 0.1


@dataclass(frozen=True, eq=False)
class Piece:
    """Some boxes of one rigid group, built as one PyBullet link.

    Attributes
    ----------
    index : int
        0 for the multibody's base; ``i >= 1`` is PyBullet link (and joint) ``i - 1``.
    group : int
        Index of its rigid group in :attr:`Realisation.links`.
    parent : int or None
        The piece it hangs from (None for the base).
    revolute : bool
        Joined to its parent by its group's servo joint (False: a fixed joint).
    frame : Frame
        Link frame in the robot frame at rest; for a revolute piece the servo's joint
        frame (the joint turns about its +Z).
    boxes : tuple of PlacedBox
        The piece's boxes, in the robot frame.
    role : str
        :data:`BASE`, :data:`HINGE`, :data:`REST`, :data:`SERVO_BASE` or :data:`GROUP`
        (a whole group, in the legacy mode).
    """

    index: int
    group: int
    parent: int | None
    revolute: bool
    frame: Frame
    boxes: tuple[PlacedBox, ...]
    role: str

    def local_boxes(self) -> list[tuple[Frame, np.ndarray, float]]:
        """The boxes in the piece frame: ``(frame, half_extents, mass)`` each."""
        inv = self.frame.inverse()
        return [(inv.compose(b.frame), b.half_extents, b.mass) for b in self.boxes]


@dataclass(frozen=True, eq=False)
class CollisionPlan:
    """The pieces of a robot and the piece pairs whose collisions are off.

    Attributes
    ----------
    mode : str
        One of :data:`SELF_COLLISION_MODES`.
    pieces : tuple of Piece
        In PyBullet order: the base first, every parent before its children.
    group_pieces : tuple of int
        For each rigid group, the piece whose frame is the group's frame (the base, or
        the servo's hinge piece).
    disabled : tuple of (int, int)
        Piece pairs ``(a, b)``, ``a < b``, that never collide, sorted.
    by_construction : tuple of (int, int)
        The subset of ``disabled`` that is in contact by construction (a servo's base
        piece with its hinge piece or with the base pieces mounted on it).
    """

    mode: str
    pieces: tuple[Piece, ...]
    group_pieces: tuple[int, ...]
    disabled: tuple[tuple[int, int], ...]
    by_construction: tuple[tuple[int, int], ...]

    @property
    def joint_pieces(self) -> tuple[int, ...]:
        """The revolute piece of each servo, in joint order (groups 1, 2, ...)."""
        return self.group_pieces[1:]

    @property
    def pybullet_flags(self) -> int:
        """The ``createMultiBody`` flags of the mode."""
        p = require("pybullet", extra="robots", purpose="the modular-robot benchmark")
        if self.mode == LEGACY_LINKS:
            return cast(int, p.URDF_USE_SELF_COLLISION)
        return cast(int, p.URDF_USE_SELF_COLLISION | p.URDF_USE_SELF_COLLISION_INCLUDE_PARENT)


def plan(realisation: Realisation, mode: str = MODULE_PAIRS, prune: bool = True,
         merge: bool = True) -> CollisionPlan:
    """Cuts a realisation into pieces and lists the piece pairs that never collide.

    Parameters
    ----------
    realisation : Realisation
        The realised robot.
    mode : str
        :data:`MODULE_PAIRS` (the default) or :data:`LEGACY_LINKS`.
    prune, merge : bool
        Measure which box pairs across a joint can touch (else: all can), and merge
        boxes into as few pieces as the filter allows (else: one piece per box). Both
        only change the cost of a step, not its physics; ``False`` is for measuring
        what they save (``benchmarks/physics_study.py --plans``).

    Returns
    -------
    CollisionPlan
    """
    if mode == LEGACY_LINKS:
        pieces = tuple(Piece(g.index, g.index, g.parent, g.parent is not None, g.frame,
                             g.boxes, GROUP) for g in realisation.links)
        return CollisionPlan(mode, pieces, tuple(range(len(pieces))), (), ())
    if mode != MODULE_PAIRS:
        raise ValueError(f"unknown self-collision mode {mode!r}; "
                         f"valid modes: {', '.join(SELF_COLLISION_MODES)}")
    return _module_pairs(realisation, prune, merge)


def _module_pairs(realisation: Realisation, prune: bool = True, merge: bool = True
                  ) -> CollisionPlan:
    modules, groups = realisation.modules, realisation.links
    boxes = [b for g in groups for b in g.boxes]
    group = np.array([g.index for g in groups for _ in g.boxes], dtype=int)
    n = len(boxes)
    position = {id(b): k for k, b in enumerate(boxes)}
    # Box-pair statuses: in contact by construction and reachable (excluded), or able to
    # touch (reachable); everything else can never touch.
    reach = np.zeros((n, n), dtype=bool)
    sides = [(np.flatnonzero(group == g.parent), np.flatnonzero(group == g.index))
             for g in groups[1:]]
    if prune:
        sweeps = reachable_across([([boxes[k] for k in inner], [boxes[k] for k in outer],
                                    g.frame.inverse())
                                   for g, (inner, outer) in zip(groups[1:], sides, strict=True)])
    else:
        sweeps = [np.ones((len(inner), len(outer)), dtype=bool) for inner, outer in sides]
    for (inner, outer), sweep in zip(sides, sweeps, strict=True):
        reach[np.ix_(inner, outer)] = sweep
    other_group = group[:, None] != group[None, :]
    adjacent = np.zeros((n, n), dtype=bool)
    for g in groups[1:]:
        adjacent[np.ix_(group == g.parent, group == g.index)] = True
    # Boxes more than one joint apart: taken as reachable.
    reach |= other_group & ~(adjacent | adjacent.T) & np.triu(np.ones((n, n), dtype=bool), 1)
    reach = reach | reach.T
    excluded = np.zeros((n, n), dtype=bool)
    for m in modules:
        if m.kind != SERVO:
            continue
        base = position[id(m.boxes[0])]
        touching = [m.boxes[1]] + [c.boxes[0] for c in modules if c.parent == m.index]
        for box in touching:
            other = position[id(box)]
            excluded[base, other] = excluded[other, base] = True
    excluded &= reach
    reach &= ~excluded
    # Pieces: start from one box each, merge greedily within each rigid group while no
    # piece pair would hold both an excluded and a reachable box pair.
    member = list(range(n))                    # box -> piece label
    pieces_of = {k: [k] for k in range(n)}
    for g in groups:
        labels: list[int] = []
        for k in np.flatnonzero(group == g.index).tolist():
            for label in labels if merge else ():
                if _can_merge(pieces_of[label], [k], member, excluded, reach):
                    pieces_of[label].append(k)
                    del pieces_of[k]
                    member[k] = label
                    break
            else:
                labels.append(k)
    return _assemble(realisation, boxes, group, pieces_of, excluded, reach)


def _can_merge(a: list[int], b: list[int], member: list[int], excluded: np.ndarray,
               reach: np.ndarray) -> bool:
    """Whether pieces ``a`` and ``b`` (box lists) can be one piece.

    They can if no other piece would then need its collisions both on (a reachable pair)
    and off (an excluded pair).
    """
    both = a + b
    labels = np.array(member)
    return not set(labels[excluded[both].any(0)]) & set(labels[reach[both].any(0)])


def _assemble(realisation: Realisation, boxes: list[PlacedBox], group: np.ndarray,
              pieces_of: dict[int, list[int]], excluded: np.ndarray, reach: np.ndarray
              ) -> CollisionPlan:
    """The plan from the box partition: frames, parents, disabled pairs."""
    modules, groups = realisation.modules, realisation.links
    frame_box = [0] * len(groups)          # the box that defines each group's frame
    for g in groups:
        first = g.boxes[0] if g.servo is None else modules[g.servo].boxes[1]
        frame_box[g.index] = next(k for k, b in enumerate(boxes) if b is first)
    label_of = {k: label for label, ks in pieces_of.items() for k in ks}
    primary = {label_of[frame_box[g.index]]: g.index for g in groups}
    ordered = sorted(pieces_of, key=lambda label: (group[label], label not in primary, label))
    index = {label: i for i, label in enumerate(ordered)}
    pieces: list[Piece] = []
    for label in ordered:
        ks = sorted(pieces_of[label])
        g = groups[group[label]]
        if label in primary:
            frame = g.frame
            if g.servo is None:
                parent, revolute, role = None, False, BASE
            else:
                base = modules[g.servo].boxes[0]
                holder = label_of[next(k for k, b in enumerate(boxes) if b is base)]
                parent, revolute, role = index[holder], True, HINGE
        else:
            frame = modules[boxes[ks[0]].module].frame
            parent, revolute = index[label_of[frame_box[g.index]]], False
            role = SERVO_BASE if all(boxes[k].part == "servo_base" for k in ks) else REST
        pieces.append(Piece(index[label], g.index, parent, revolute, frame,
                            tuple(boxes[k] for k in ks), role))
    disabled, by_construction = set(), set()
    for a, b in combinations(range(len(pieces)), 2):
        ka, kb = pieces_of[ordered[a]], pieces_of[ordered[b]]
        block = np.ix_(ka, kb)
        if not reach[block].any():
            disabled.add((a, b))
        if excluded[block].any():
            by_construction.add((a, b))
    group_pieces = [index[label_of[frame_box[g.index]]] for g in groups]
    return _depth_first(pieces, group_pieces, disabled, by_construction)


def _depth_first(pieces: list[Piece], group_pieces: list[int],
                 disabled: set[tuple[int, int]], by_construction: set[tuple[int, int]]
                 ) -> CollisionPlan:
    """The plan with its pieces renumbered in PyBullet's link order.

    ``createMultiBody`` numbers links depth first from the base, each link's children
    in the order they were given; so the pieces are put in that order here, and a
    piece's index is its PyBullet link index plus one.
    """
    kids: dict[int | None, list[int]] = {q.index: [] for q in pieces}
    for q in pieces[1:]:
        kids[q.parent].append(q.index)
    order: list[int] = []
    stack = [0]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(kids[i]))
    new = {old: k for k, old in enumerate(order)}
    renumbered = tuple(Piece(new[q.index], q.group, None if q.parent is None else new[q.parent],
                             q.revolute, q.frame, q.boxes, q.role)
                       for q in (pieces[i] for i in order))

    def pairs(old: set[tuple[int, int]]) -> tuple[tuple[int, int], ...]:
        return tuple(sorted((min(new[a], new[b]), max(new[a], new[b])) for a, b in old))

    return CollisionPlan(MODULE_PAIRS, renumbered, tuple(new[g] for g in group_pieces),
                         pairs(disabled), pairs(by_construction))


def _in_joint(boxes: Sequence[PlacedBox], to_joint: Frame
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    frames = [to_joint.compose(b.frame) for b in boxes]
    centres = np.array([f.position for f in frames]).reshape(-1, 3)
    rotations = np.array([f.rotation for f in frames]).reshape(-1, 3, 3)
    halves = np.array([b.half_extents for b in boxes]).reshape(-1, 3)
    return centres, rotations, halves


def _cylinder_bounds(centres: np.ndarray, rotations: np.ndarray, halves: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Radial (from the Z axis) and height ranges of axis-aligned boxes."""
    extent = matvec3(np.abs(rotations), halves)
    lo, hi = centres - extent, centres + extent
    near = np.stack([np.maximum(0.0, np.maximum(lo[:, k], -hi[:, k])) for k in (0, 1)], -1)
    far = np.stack([np.maximum(np.abs(lo[:, k]), np.abs(hi[:, k])) for k in (0, 1)], -1)
    return _radius(near), _radius(far), lo[:, 2], hi[:, 2]


def _radius(xy: np.ndarray) -> np.ndarray:
    """``(n,)`` distances from the Z axis of ``(n, 2)`` points, ``sqrt(x x + y y)``."""
    radius: np.ndarray = np.sqrt(xy[:, 0] * xy[:, 0] + xy[:, 1] * xy[:, 1])
    return radius


def reachable(fixed: Sequence[PlacedBox], moving: Sequence[PlacedBox], to_joint: Frame,
              margin: float = PRUNE_MARGIN, limit: float = SWEEP_LIMIT,
              step: float = SWEEP_STEP) -> np.ndarray:
    """Which boxes on a servo's moving side can come near which boxes on its fixed side.

    The moving boxes turn about the joint's +Z axis through every angle of
    ``[-limit, limit]``; a pair is reachable when the boxes come within ``margin`` of
    each other at some angle. Boxes whose radial or height ranges about the axis stay
    apart by more than the margin cannot meet; the others are tested by the signed
    :func:`~qdmod.robots.separation.separation` at angles :data:`COARSE_STEP` apart, and
    the pairs this leaves undecided at angles ``step`` apart, with the distance a box can
    move between two samples added to the margin (so the test errs towards "reachable").

    Parameters
    ----------
    fixed, moving : sequence of PlacedBox
        Boxes in the robot frame at joint angle 0.
    to_joint : Frame
        Robot frame to the joint frame (the inverse of the joint frame).
    margin, limit, step : float
        See above (m, rad, rad).

    Returns
    -------
    numpy.ndarray
        ``(len(fixed), len(moving))`` bool.
    """
    return reachable_across([(fixed, moving, to_joint)], margin, limit, step)[0]


def reachable_across(joints: Sequence[tuple[Sequence[PlacedBox], Sequence[PlacedBox], Frame]],
                     margin: float = PRUNE_MARGIN, limit: float = SWEEP_LIMIT,
                     step: float = SWEEP_STEP) -> list[np.ndarray]:
    """:func:`reachable` for several joints at once (one batched sweep for all).

    Parameters
    ----------
    joints : sequence of (fixed, moving, to_joint)
        The arguments of :func:`reachable`, per joint.

    Returns
    -------
    list of numpy.ndarray
        One ``(len(fixed), len(moving))`` bool matrix per joint.
    """
    outs = [np.zeros((len(f), len(m)), dtype=bool) for f, m, _ in joints]
    blocks = []                      # per joint: (index, i, j, boxes of the pairs)
    for index, (fixed, moving, to_joint) in enumerate(joints):
        if not len(fixed) or not len(moving):
            continue
        ca, ra, ha = _in_joint(fixed, to_joint)
        cb, rb, hb = _in_joint(moving, to_joint)
        a_near, a_far, a_low, a_high = _cylinder_bounds(ca, ra, ha)
        b_near, b_far, b_low, b_high = _cylinder_bounds(cb, rb, hb)
        slack = margin + b_far * step                                  # (m,)
        apart = ((a_low[:, None] - b_high[None] > slack[None])
                 | (b_low[None] - a_high[:, None] > slack[None])
                 | (a_near[:, None] - b_far[None] > slack[None])
                 | (b_near[None] - a_far[:, None] > slack[None]))
        i, j = np.nonzero(~apart)
        blocks.append((np.full(len(i), index), i, j, ca[i], ra[i], ha[i], cb[j], rb[j],
                       hb[j], b_far[j]))
    if not blocks:
        return outs
    joint, i, j, ca, ra, ha, cb, rb, hb, far_b = (np.concatenate(x)
                                                 for x in zip(*blocks, strict=True))
    # Coarse angles first: a pair within the margin at a sampled angle is reachable, one
    # farther than margin plus the coarse slack at every sample is not. The pairs in
    # between are sampled at the fine step, but only within a coarse step of the coarse
    # angles that left them undecided: everywhere else they are already known apart.
    coarse = np.arange(-limit, limit + COARSE_STEP / 2, COARSE_STEP)
    gap = _turned_gaps(ca, ra, ha, cb, rb, hb, np.broadcast_to(coarse, (len(i), len(coarse))))
    hit = cast(np.ndarray, (gap <= margin).any(-1))  # (pairs,): reduced over the angles
    close = (gap <= (margin + far_b * COARSE_STEP)[:, None]) & ~hit[:, None]
    pair, sample = np.nonzero(close)
    if len(pair):
        offsets = np.arange(-COARSE_STEP, COARSE_STEP + step / 2, step)
        angles = np.clip(coarse[sample][:, None] + offsets[None], -limit, limit)
        fine = _turned_gaps(ca[pair], ra[pair], ha[pair], cb[pair], rb[pair], hb[pair],
                            angles)
        touched = (fine <= (margin + far_b[pair] * step)[:, None]).any(-1)
        hit[pair[touched]] = True
    for index, a, b in zip(joint[hit], i[hit], j[hit], strict=True):
        outs[index][a, b] = True
    return outs


def _turned_gaps(ca: np.ndarray, ra: np.ndarray, ha: np.ndarray, cb: np.ndarray,
                 rb: np.ndarray, hb: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """``(p, k)`` separations of ``p`` box pairs, the second box turned ``k`` ways.

    The second box of pair ``q`` is turned about +Z by each of ``angles[q]`` (``angles``
    is ``(p, k)``).
    """
    turn = rotation_z(angles)                                          # (p, k, 3, 3)
    moved_c = matvec3(turn, cb[:, None])                               # (p, k, 3)
    moved_r = matmul3(turn, rb[:, None])                               # (p, k, 3, 3)
    return separation(ca[:, None], ra[:, None], ha[:, None], moved_c, moved_r,
                      hb[:, None])
