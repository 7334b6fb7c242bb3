"""Where every module of a morphology goes, which ones fit, and how they group into links.

:func:`realise` places the modules of a :class:`~qdmod.robots.morphology.Morphology` in
space with all servo joints at angle 0, tests each one against the modules already
placed and against the ground, and groups the realised modules into rigid links.

Conventions
-----------
* The *robot frame*: the ground is the plane ``z = 0``; the root Rect's box is centred on
  ``(0, 0, RECT_SIZE / 2)`` with its bottom face on the ground and its own axes along
  the robot frame's (its front face looks along +X). A terrain spawns a robot by
  translating the robot frame (see :mod:`qdmod.robots.terrains`).
* A module's frame sits on its input face (see :mod:`qdmod.robots.modules`). A child's
  frame is its parent part's frame, moved to the face, turned into the face frame
  (:func:`~qdmod.robots.modules.face_frame`) and then turned by ``rotation`` quarter
  turns about the connection axis (:func:`~qdmod.robots.modules.rotation_about_x`).
  Rotations are products of exact signed permutation matrices.
* A servo's *joint frame* is its moving part's frame: origin on the joint, joint axis
  along its local +Z; the servo's faces and moving box are given in it.
* Overlaps use the real rotated boxes (separating-axis test for oriented boxes).
  Boxes that interpenetrate by at most :data:`OVERLAP_TOLERANCE` along some axis
  touch rather than overlap, so a child sitting face to face on its parent (or next to
  a sibling) fits. Modules are tried in :meth:`Morphology.walk` order; one that would
  overlap an already realised module or reach below the ground is not realised, and
  neither is its subtree. The modules beyond ``max_depth`` or after the first
  ``max_modules`` realised ones are not realised either, nor (a PyBullet limit that
  random trees of 20 modules have not been seen to reach) a module whose box would
  make its link need more than :data:`MAX_LINK_BOXES` boxes after
  :func:`merge_boxes`.
* Links: link 0 (the *base*) holds the root and everything rigidly attached to it up to
  the first servo joints, servo base boxes included; every realised servo starts one
  link with its moving box and everything rigidly attached after it. Links are in
  joint order (the servos in walk order), so a link's parent always comes first, and
  link ``i >= 1`` is PyBullet link ``i - 1`` moved by PyBullet joint ``i - 1``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from qdmod.robots.modules import (
    FACES,
    RECT,
    RECT_BOX,
    RECT_SIZE,
    SERVO,
    SERVO_JOINT_POSITION,
    SERVO_MOVING_BOX,
    Box,
    face_frame,
    free_face_names,
    rotation_about_x,
    servo_base_box,
)
from qdmod.robots.morphology import MAX_DEPTH, MAX_MODULES, Module, Morphology
from qdmod.robots.small_linalg import dot3, matmul3, matvec3, rmatvec3

#: Interpenetration (m) below which two boxes, or a box and the ground, only touch.
OVERLAP_TOLERANCE = 1e-4
#: Box part names, as in :attr:`PlacedBox.part`.
PARTS = ("rect", "servo_base", "servo_moving")
#: Most collision boxes one link may have: PyBullet's compound shapes hold at most 16
#: (``createCollisionShapeArray`` silently drops the rest).
MAX_LINK_BOXES = 16
#: Collision geometry is snapped to this grid (m) before boxes are merged and shapes made.
GRID = 1e-9


@dataclass(frozen=True, eq=False)
class Frame:
    """A rigid transform: ``x_parent = rotation @ x_local + position``.

    Attributes
    ----------
    rotation : numpy.ndarray
        ``(3, 3)`` rotation matrix; its columns are the local axes in the parent frame.
    position : numpy.ndarray
        ``(3,)`` origin of the local frame in the parent frame.
    """

    rotation: np.ndarray
    position: np.ndarray

    @classmethod
    def identity(cls) -> Frame:
        """The identity transform."""
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def translation(cls, offset: ArrayLike) -> Frame:
        """A pure translation by ``offset`` ``(3,)``."""
        return cls(np.eye(3), np.asarray(offset, dtype=float))

    def compose(self, other: Frame) -> Frame:
        """``self * other``: ``other`` is expressed in this frame."""
        return Frame(matmul3(self.rotation, other.rotation),
                     self.position + matvec3(self.rotation, other.position))

    def inverse(self) -> Frame:
        """The inverse transform."""
        return Frame(self.rotation.T, -rmatvec3(self.rotation, self.position))

    def apply(self, point: Sequence[float]) -> np.ndarray:
        """A point ``(3,)`` of the local frame, in the parent frame."""
        applied: np.ndarray = self.position + matvec3(self.rotation, point)
        return applied

    def quaternion(self) -> tuple[float, float, float, float]:
        """The rotation as a PyBullet quaternion ``(x, y, z, w)``."""
        return matrix_to_quaternion(self.rotation)


def matrix_to_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` of a rotation matrix ``(3, 3)`` (Shepperd's method)."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s
    x, y, z, w = (float(v) for v in q)
    if w < 0.0:  # one canonical sign
        x, y, z, w = -x, -y, -z, -w
    return x, y, z, w


@dataclass(frozen=True, eq=False)
class PlacedBox:
    """One solid box of a realised module, placed in the robot frame.

    Attributes
    ----------
    frame : Frame
        Centre and orientation of the box.
    half_extents : numpy.ndarray
        ``(3,)`` half sizes along the box's own axes (m).
    mass : float
        kg.
    module : int
        Index of its module in :attr:`Realisation.modules`.
    part : str
        One of :data:`PARTS`.
    """

    frame: Frame
    half_extents: np.ndarray
    mass: float
    module: int
    part: str


@dataclass(frozen=True, eq=False)
class PlacedModule:
    """A realised module.

    Attributes
    ----------
    module : Module
        The genome node.
    index : int
        Its position in :attr:`Realisation.modules` (walk order of realised modules).
    parent : int or None
        Index of the parent's :class:`PlacedModule`; None for the root.
    face : str or None
        The parent's face it hangs from; None for the root.
    depth : int
        Depth in the tree (root 0).
    frame : Frame
        Module frame (on its input face) in the robot frame, joints at angle 0.
    joint_frame : Frame or None
        Servo only: the moving part's frame (origin on the joint, axis local +Z).
    boxes : tuple of PlacedBox
        One box for a Rect; base then moving box for a servo.
    link : int
        The link holding the module's first box (its Rect box or servo base box).
    moving_link : int or None
        Servo only: the link its joint moves (its moving box and what hangs from it).
    """

    module: Module
    index: int
    parent: int | None
    face: str | None
    depth: int
    frame: Frame
    joint_frame: Frame | None
    boxes: tuple[PlacedBox, ...]
    link: int
    moving_link: int | None

    @property
    def kind(self) -> str:
        """"rect" or "servo"."""
        return self.module.kind


@dataclass(frozen=True, eq=False)
class Link:
    """A rigid group of boxes: the base or one servo's moving side.

    Attributes
    ----------
    index : int
        0 for the base; ``i >= 1`` is PyBullet link and joint ``i - 1``.
    parent : int or None
        Index of the parent link; None for the base.
    frame : Frame
        Link frame in the robot frame at joint angle 0: the root's module frame for the
        base, the servo's joint frame otherwise.
    boxes : tuple of PlacedBox
        The link's boxes, in the robot frame.
    servo : int or None
        Index of the :class:`PlacedModule` whose joint moves this link.
    """

    index: int
    parent: int | None
    frame: Frame
    boxes: tuple[PlacedBox, ...]
    servo: int | None

    def local_boxes(self) -> list[tuple[Frame, np.ndarray, float]]:
        """The boxes in the link frame: ``(frame, half_extents, mass)`` each."""
        inv = self.frame.inverse()
        return [(inv.compose(b.frame), b.half_extents, b.mass) for b in self.boxes]

    def collision_boxes(self) -> list[tuple[tuple[int, int, int], tuple[int, int, int]]]:
        """The link's solid as few axis-aligned boxes (link frame), see :func:`merge_boxes`."""
        return merge_boxes(self.local_boxes())


@dataclass(frozen=True, eq=False)
class Realisation:
    """What of a morphology is built, where, and in which links.

    Attributes
    ----------
    modules : tuple of PlacedModule
        Realised modules in walk order; ``modules[0]`` is the root.
    links : tuple of Link
        ``links[0]`` is the base, then one link per realised servo in joint order.
    unrealised : tuple of Module
        Genome modules that were not realised (with all their descendants), walk order.
    """

    modules: tuple[PlacedModule, ...]
    links: tuple[Link, ...]
    unrealised: tuple[Module, ...]

    @property
    def joints(self) -> tuple[PlacedModule, ...]:
        """The realised servos, in joint order (:meth:`Morphology.walk` order)."""
        # every link past the base is moved by a servo
        return tuple(self.modules[cast(int, link.servo)] for link in self.links[1:])

    @property
    def controllers(self) -> np.ndarray:
        """``(n_joints, 4)`` controller parameters of the realised servos, joint order.

        A servo without a controller gets all zeros (it holds its joint at 0).
        """
        rows = [m.module.controller.as_array() if m.module.controller is not None
                else np.array([0.0, 1.0, 0.0, 0.0]) for m in self.joints]
        return np.array(rows, dtype=np.float64).reshape(len(rows), 4)

    @property
    def counts(self) -> tuple[int, int]:
        """``(realised Rect modules, realised servo modules)``: the descriptors."""
        kinds = [m.kind for m in self.modules]
        return kinds.count(RECT), kinds.count(SERVO)

    @property
    def boxes(self) -> tuple[PlacedBox, ...]:
        """Every realised box, in module order."""
        return tuple(b for m in self.modules for b in m.boxes)


#: The root module's frame in the robot frame: root box centred on (0, 0, RECT_SIZE / 2).
ROOT_FRAME = Frame.translation((-RECT_SIZE / 2, 0.0, RECT_SIZE / 2))


_CHILD_LOCAL: dict[tuple[str, str, int], Frame] = {}


def child_frame(part_frame: Frame, face_name: str, kind: str, rotation: int) -> Frame:
    """The frame of a child module hanging from face ``face_name`` of a part.

    Parameters
    ----------
    part_frame : Frame
        The parent's part frame: module frame of a Rect, joint frame of a servo.
    face_name : str
        A face of the parent's type ``kind``.
    kind : str
        The *parent's* module type.
    rotation : int
        The child's quarter turns about the connection axis.
    """
    key = (kind, face_name, rotation % 4)
    local = _CHILD_LOCAL.get(key)
    if local is None:
        face = FACES[kind][face_name]
        local = Frame(matmul3(face_frame(face), rotation_about_x(rotation)),
                      np.asarray(face.position, dtype=float))
        _CHILD_LOCAL[key] = local
    return part_frame.compose(local)


def _place_box(frame: Frame, box: Box, module: int, part: str) -> PlacedBox:
    centre = frame.compose(Frame.translation(box.center))
    return PlacedBox(centre, np.asarray(box.half_extents, dtype=float), box.mass, module, part)


def module_boxes(kind: str, frame: Frame, index: int = -1,
                 servo_base_length: float | None = None
                 ) -> tuple[tuple[PlacedBox, ...], Frame | None]:
    """The boxes of a module of type ``kind`` at ``frame``, and its joint frame.

    Returns ``((box, ...), joint_frame)``; the joint frame is None for a Rect. A servo's
    base is ``servo_base_length`` (m) long, its joint at the base's far face (None: the
    benchmark's 0.055 m, :func:`~qdmod.robots.modules.servo_base_box`).
    """
    if kind == RECT:
        return (_place_box(frame, RECT_BOX, index, "rect"),), None
    if kind == SERVO:
        joint_position = (SERVO_JOINT_POSITION if servo_base_length is None
                          else (servo_base_length, 0.0, 0.0))
        joint = frame.compose(Frame.translation(joint_position))
        return (_place_box(frame, servo_base_box(servo_base_length), index, "servo_base"),
                _place_box(joint, SERVO_MOVING_BOX, index, "servo_moving")), joint
    raise ValueError(f"unknown module type {kind!r}")


def below_ground(box: PlacedBox, tolerance: float = OVERLAP_TOLERANCE) -> bool:
    """Whether ``box`` reaches more than ``tolerance`` below the ground plane ``z = 0``."""
    reach = dot3(np.abs(box.frame.rotation[2]), box.half_extents)
    return bool(box.frame.position[2] - reach < -tolerance)


_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def boxes_overlap(boxes: Sequence[PlacedBox], others: Sequence[PlacedBox],
                  tolerance: float = OVERLAP_TOLERANCE) -> np.ndarray:
    """Separating-axis test of oriented boxes, every box of ``boxes`` against ``others``.

    Two boxes overlap when, on each of the 15 candidate separating axes (the 3 face
    normals of each box and the 9 cross products of their edges), their projections
    interpenetrate by more than ``tolerance`` metres. Cross products of parallel edges
    are not axes (they are covered by the face normals).

    Returns
    -------
    numpy.ndarray
        ``(len(boxes), len(others))`` bool.
    """
    if not boxes or not others:
        return np.zeros((len(boxes), len(others)), dtype=bool)
    ra = np.stack([b.frame.rotation for b in boxes])[:, None]          # (m, 1, 3, 3)
    ca = np.stack([b.frame.position for b in boxes])[:, None]          # (m, 1, 3)
    ha = np.stack([b.half_extents for b in boxes])[:, None]            # (m, 1, 3)
    rb = np.stack([o.frame.rotation for o in others])[None]            # (1, n, 3, 3)
    cb = np.stack([o.frame.position for o in others])[None]
    hb = np.stack([o.half_extents for o in others])[None]
    # Everything in A's frame: r[i, j] = A_i . B_j, t = A^T (cb - ca).
    r = matmul3(np.swapaxes(ra, -1, -2), rb)                           # (m, n, 3, 3)
    t = rmatvec3(ra, cb - ca)                                          # (m, n, 3)
    ar = np.abs(r)
    # Face normals of A (rows i) and of B (columns j).
    pen_a = ha + matvec3(ar, hb) - np.abs(t)
    pen_b = rmatvec3(ar, ha) + hb - np.abs(rmatvec3(r, t))
    # Edge cross products A_i x B_j, lengths sin(angle(A_i, B_j)).
    rad_a = (ha[..., _NEXT, None] * ar[..., _PREV, :] + ha[..., _PREV, None] * ar[..., _NEXT, :])
    rad_b = (hb[..., None, _NEXT] * ar[..., :, _PREV] + hb[..., None, _PREV] * ar[..., :, _NEXT])
    dist = np.abs(t[..., _PREV, None] * r[..., _NEXT, :] - t[..., _NEXT, None] * r[..., _PREV, :])
    length = np.sqrt(np.clip(1.0 - r * r, 0.0, None))
    valid = length > 1e-6
    pen_x = np.where(valid, (rad_a + rad_b - dist) / np.where(valid, length, 1.0), np.inf)
    separated: np.ndarray = ((pen_a <= tolerance).any(-1) | (pen_b <= tolerance).any(-1)
                             | (pen_x <= tolerance).any((-1, -2)))
    return ~separated


def axis_aligned(rotation: np.ndarray) -> bool:
    """Whether a rotation only permutes and flips axes (all quarter-turn products do)."""
    return bool(np.all((rotation == 0.0) | (np.abs(rotation) == 1.0)))


class _Placed:
    """The boxes placed so far, as arrays, for fast overlap tests."""

    def __init__(self, capacity: int) -> None:
        self.boxes: list[PlacedBox] = []
        self.centres = np.empty((capacity, 3))
        self.extents = np.empty((capacity, 3))
        self.aligned = True

    def add(self, boxes: Sequence[PlacedBox]) -> None:
        for b in boxes:
            n = len(self.boxes)
            self.centres[n] = b.frame.position
            self.extents[n] = matvec3(np.abs(b.frame.rotation), b.half_extents)
            self.aligned = self.aligned and axis_aligned(b.frame.rotation)
            self.boxes.append(b)

    def overlap(self, boxes: Sequence[PlacedBox], tolerance: float) -> bool:
        """Whether any of ``boxes`` overlaps a placed box (see :func:`boxes_overlap`)."""
        n = len(self.boxes)
        if n == 0:
            return False
        if self.aligned and all(axis_aligned(b.frame.rotation) for b in boxes):
            # Axis-aligned boxes: the 15 SAT axes reduce exactly to X, Y and Z.
            centres = np.stack([b.frame.position for b in boxes])[:, None]
            extents = np.stack([matvec3(np.abs(b.frame.rotation), b.half_extents)
                                for b in boxes])[:, None]
            pen = extents + self.extents[None, :n] - np.abs(centres - self.centres[None, :n])
            return bool((pen > tolerance).all(-1).any())
        return bool(boxes_overlap(boxes, self.boxes, tolerance).any())


def merge_boxes(boxes: Sequence[tuple[Frame, np.ndarray, float]]
                ) -> list[tuple[tuple[int, int, int], tuple[int, int, int]]]:
    """Merges boxes that share a whole face, keeping their union exactly.

    The boxes of one link are all turned by quarter turns relative to each other, so in
    the link frame they are axis-aligned. Their corners are snapped to :data:`GRID`;
    then, along X, Y and Z in turn and until nothing changes, boxes with the same
    cross-section that touch end to end become one. Fewer boxes mean fewer contact
    points (each box on the ground makes up to four) and fit PyBullet's compound limit.

    Parameters
    ----------
    boxes : sequence of (Frame, numpy.ndarray, float)
        ``(frame, half_extents, mass)`` in the link frame (:meth:`Link.local_boxes`).

    Returns
    -------
    list of (lo, hi)
        Integer corners in units of :data:`GRID`, sorted.
    """
    cuboids = set()
    for frame, half, _ in boxes:
        extent = matvec3(np.abs(frame.rotation), half)
        lo = np.round((frame.position - extent) / GRID).astype(np.int64)
        hi = np.round((frame.position + extent) / GRID).astype(np.int64)
        cuboids.add((tuple(lo.tolist()), tuple(hi.tolist())))
    changed = True
    while changed:
        changed = False
        for axis in range(3):
            others = [k for k in range(3) if k != axis]
            ordered = sorted(cuboids, key=lambda c: (*(c[0][k] for k in others),
                                                     *(c[1][k] for k in others), c[0][axis]))
            merged: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
            for lo, hi in ordered:
                if merged:
                    plo, phi = merged[-1]
                    if (all(plo[k] == lo[k] and phi[k] == hi[k] for k in others)
                            and phi[axis] == lo[axis]):
                        merged[-1] = (plo, tuple(hi[k] if k == axis else phi[k]
                                                 for k in range(3)))
                        changed = True
                        continue
                merged.append((lo, hi))
            cuboids = set(merged)
    return sorted(cuboids)


def realise(morphology: Morphology, max_modules: int = MAX_MODULES,
            max_depth: int = MAX_DEPTH,
            tolerance: float = OVERLAP_TOLERANCE,
            servo_base_length: float | None = None) -> Realisation:
    """Places a morphology's modules, drops those that do not fit, and groups links.

    Parameters
    ----------
    morphology : Morphology
        The genome; its root must be a Rect.
    max_modules, max_depth : int
        Modules after the first ``max_modules`` realised ones, or deeper than
        ``max_depth``, are not realised.
    tolerance : float
        See :data:`OVERLAP_TOLERANCE`.
    servo_base_length : float or None
        Length (m) of every servo's base box (:func:`module_boxes`); None: the
        benchmark's. A run's :attr:`~qdmod.robots.physics.Physics.servo_base_length`.

    Raises
    ------
    ValueError
        If the root is not a Rect, or a child hangs from a face its parent does not offer.
    """
    if morphology.root.kind != RECT:
        raise ValueError(f"the root must be a {RECT!r} module, got {morphology.root.kind!r}")
    placed: list[PlacedModule] = []
    by_id: dict[int, int] = {}                  # id(Module) -> index in placed
    all_boxes = _Placed(2 * morphology.size())
    links: list[dict[str, Any]] = [dict(parent=None, frame=ROOT_FRAME, boxes=[], servo=None)]
    unrealised: list[Module] = []
    for module, parent, face, depth in morphology.walk():
        if parent is not None and id(parent) not in by_id:
            unrealised.append(module)           # its parent is not realised
            continue
        if parent is None:
            frame, parent_index, link = ROOT_FRAME, None, 0
        else:
            parent_index = by_id[id(parent)]
            pm = placed[parent_index]
            if face not in free_face_names(pm.kind, pm.parent is None):
                raise ValueError(f"a {pm.kind} module has no free face {face!r} "
                                 f"(faces: {free_face_names(pm.kind, pm.parent is None)})")
            if pm.kind == SERVO:
                assert pm.joint_frame is not None and pm.moving_link is not None  # a servo's
                part_frame, link = pm.joint_frame, pm.moving_link
            else:
                part_frame, link = pm.frame, pm.link
            frame = child_frame(part_frame, face, pm.kind, module.rotation)
        index = len(placed)
        boxes, joint_frame = module_boxes(module.kind, frame, index, servo_base_length)
        fits = (depth <= max_depth and index < max_modules
                and not any(below_ground(b, tolerance) for b in boxes)
                and not all_boxes.overlap(boxes, tolerance)
                and _fits_link(links[link], boxes[0]))
        if not fits:
            unrealised.append(module)
            continue
        moving_link = None
        links[link]["boxes"].append(boxes[0])
        if module.kind == SERVO:
            moving_link = len(links)
            links.append(dict(parent=link, frame=joint_frame, boxes=[boxes[1]], servo=index))
        placed.append(PlacedModule(module, index, parent_index, face, depth, frame,
                                   joint_frame, boxes, link, moving_link))
        by_id[id(module)] = index
        all_boxes.add(boxes)
    built = tuple(Link(i, d["parent"], d["frame"], tuple(d["boxes"]), d["servo"])
                  for i, d in enumerate(links))
    return Realisation(tuple(placed), built, tuple(unrealised))


def _fits_link(link: dict[str, Any], box: PlacedBox) -> bool:
    """Whether ``box`` can join ``link`` within :data:`MAX_LINK_BOXES` merged boxes."""
    if len(link["boxes"]) < MAX_LINK_BOXES:
        return True
    inv = link["frame"].inverse()
    local = [(inv.compose(b.frame), b.half_extents, b.mass) for b in [*link["boxes"], box]]
    return len(merge_boxes(local)) <= MAX_LINK_BOXES


def mass_properties(boxes: Sequence[tuple[Frame, np.ndarray, float]]
                    ) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia tensor of solid boxes.

    Parameters
    ----------
    boxes : sequence of (Frame, numpy.ndarray, float)
        ``(frame, half_extents, mass)`` per box, all in one frame (as from
        :meth:`Link.local_boxes`).

    Returns
    -------
    mass : float
    com : numpy.ndarray
        ``(3,)`` centre of mass.
    inertia : numpy.ndarray
        ``(3, 3)`` inertia tensor about the centre of mass, in the same frame.
    """
    mass = float(sum(m for _, _, m in boxes))
    com = sum((m * f.position for f, _, m in boxes), np.zeros(3)) / mass
    inertia = np.zeros((3, 3))
    for frame, half, m in boxes:
        turned, shifted = box_inertia(frame, half, m, com)
        inertia += turned
        inertia += shifted
    return mass, com, inertia


def box_inertia(frame: Frame, half_extents: ArrayLike, mass: float, point: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The two terms of a solid box's inertia tensor about ``point``, in its parent frame.

    Written out elementwise (:mod:`qdmod.robots.small_linalg`), so the bits do not
    depend on the CPU's BLAS kernels.

    Parameters
    ----------
    frame : Frame
        The box's centre and axes.
    half_extents : array_like
        ``(3,)`` half sizes along the box's axes (m).
    mass : float
        kg.
    point : numpy.ndarray
        ``(3,)`` the reference point (the centre of mass of a group of boxes).

    Returns
    -------
    turned : numpy.ndarray
        ``(3, 3)`` the box's tensor about its centre, turned into the parent frame.
    shifted : numpy.ndarray
        ``(3, 3)`` the parallel-axis term of moving it to ``point``.
    """
    size2 = (2.0 * np.asarray(half_extents, dtype=np.float64)) ** 2
    total = size2[0] + size2[1] + size2[2]
    local = np.diag(mass / 12.0 * (total - size2))            # solid box about its centre
    d = frame.position - point
    turned = matmul3(matmul3(frame.rotation, local), frame.rotation.T)
    return turned, mass * (dot3(d, d) * np.eye(3) - np.outer(d, d))
