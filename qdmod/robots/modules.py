"""The two module types of the benchmark: their boxes, masses, faces and joint.

Conventions (every module, in its own frame, in metres):

* the module attaches to its parent through its *input face*, centred on the origin,
  and extends along +X away from the parent; +Z is "up" in the module's own frame;
* a child attaches to one of the module's *faces*: a point on the module's surface and
  an outward normal; the child's frame is the face frame (see :data:`FACE_FRAMES`),
  turned by ``rotation * 90`` degrees about the outward normal (the connection axis);
* the root is a Rect whose "back" face is free (it has no parent); on any other Rect the
  "back" face is its input face, so it offers front, left, right and top only. No
  module has a face at its bottom.

Physical values follow the paper's modules (EMeRGE, Dynamixel AX-18 class servo).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Edge of the cubic Rect module (m).
RECT_SIZE = 0.061
#: Mass of the Rect module (kg).
RECT_MASS = 0.1
#: Servo base box (fixed to the parent), x by y by z (m).
SERVO_BASE_SIZE = (0.055, 0.061, 0.061)
#: Servo moving box (after the joint), x by y by z (m).
SERVO_MOVING_SIZE = (0.061, 0.055, 0.055)
#: Mass of each servo box (kg).
SERVO_PART_MASS = 0.0825
#: Joint limit of the servo (rad), enforced by the physics.
JOINT_LIMIT = 1.57
#: Maximum servo torque (N m).
MAX_TORQUE = 1.8
#: Maximum servo velocity (rad/s).
MAX_VELOCITY = 6.2
#: Lateral friction of every part and of the ground.
FRICTION = 0.9

RECT = "rect"
SERVO = "servo"
MODULE_TYPES = (RECT, SERVO)


@dataclass(frozen=True)
class Box:
    """A solid box of a module: half extents and centre in the part's frame, mass."""

    half_extents: tuple[float, float, float]
    center: tuple[float, float, float]
    mass: float


@dataclass(frozen=True)
class Face:
    """A connection site: position on the surface and outward normal, in the part frame."""

    name: str
    position: tuple[float, float, float]
    normal: tuple[float, float, float]


def _face(name: str, position: tuple[float, float, float],
          normal: tuple[float, float, float]) -> Face:
    return Face(name, position, normal)


_R = RECT_SIZE
_BX, _BY, _BZ = SERVO_BASE_SIZE
_MX, _MY, _MZ = SERVO_MOVING_SIZE

#: Rect: one box; faces front / left / right / top, plus back on the root only.
RECT_BOX = Box((_R / 2, _R / 2, _R / 2), (_R / 2, 0.0, 0.0), RECT_MASS)
RECT_FACES: dict[str, Face] = {
    "front": _face("front", (_R, 0.0, 0.0), (1.0, 0.0, 0.0)),
    "left": _face("left", (_R / 2, _R / 2, 0.0), (0.0, 1.0, 0.0)),
    "right": _face("right", (_R / 2, -_R / 2, 0.0), (0.0, -1.0, 0.0)),
    "top": _face("top", (_R / 2, 0.0, _R / 2), (0.0, 0.0, 1.0)),
    "back": _face("back", (0.0, 0.0, 0.0), (-1.0, 0.0, 0.0)),
}
#: Faces only the root Rect offers (on other Rects it is the input face).
ROOT_ONLY_FACES = ("back",)

#: Servo: the base box is rigidly attached to the parent; the moving box turns about the
#: joint at the base's far face, about the module's local Z axis.
SERVO_BASE_BOX = Box((_BX / 2, _BY / 2, _BZ / 2), (_BX / 2, 0.0, 0.0), SERVO_PART_MASS)
SERVO_JOINT_POSITION = (_BX, 0.0, 0.0)
#: The servo base length (m) that gives the original framework's spacing: a Rect
#: attached through a servo 0.143 m from its parent Rect's centre (0.0305 + 0.021 + 0.061
#: + 0.0305), where qdmod's 0.055 m base gives 0.177 m (ablation ``original-spacing``).
ORIGINAL_SERVO_BASE_LENGTH = 0.021


def servo_base_box(length: float | None = None) -> Box:
    """The servo's base box, ``length`` (m) along the module's X axis.

    None: :data:`SERVO_BASE_BOX` (0.055 m). Another length keeps the base's width,
    height and mass and moves the joint to its far face (see
    :data:`ORIGINAL_SERVO_BASE_LENGTH`).
    """
    if length is None:
        return SERVO_BASE_BOX
    return Box((length / 2, _BY / 2, _BZ / 2), (length / 2, 0.0, 0.0), SERVO_PART_MASS)
SERVO_JOINT_AXIS = (0.0, 0.0, 1.0)
#: The moving box in the moving part's frame, whose origin is the joint.
SERVO_MOVING_BOX = Box((_MX / 2, _MY / 2, _MZ / 2), (_MX / 2, 0.0, 0.0), SERVO_PART_MASS)
#: Servo faces, on the moving part, in the moving part's frame (origin at the joint).
SERVO_FACES: dict[str, Face] = {
    "front": _face("front", (_MX, 0.0, 0.0), (1.0, 0.0, 0.0)),
    "left": _face("left", (_MX / 2, _MY / 2, 0.0), (0.0, 1.0, 0.0)),
    "right": _face("right", (_MX / 2, -_MY / 2, 0.0), (0.0, -1.0, 0.0)),
}

#: Faces by module type.
FACES: dict[str, dict[str, Face]] = {RECT: RECT_FACES, SERVO: SERVO_FACES}


def free_face_names(kind: str, is_root: bool) -> tuple[str, ...]:
    """The faces a module of ``kind`` offers to children (in a fixed, documented order)."""
    if kind not in FACES:
        raise ValueError(f"unknown module type {kind!r}; valid types: {MODULE_TYPES}")
    names = tuple(FACES[kind])
    if kind == RECT and not is_root:
        names = tuple(n for n in names if n not in ROOT_ONLY_FACES)
    return names


def face_frame(face: Face) -> np.ndarray:
    """Rotation matrix whose columns are the child's X, Y, Z axes for an unrotated child.

    X is the face's outward normal. For side faces Z stays the parent's Z; for the top
    face the child's Z is the parent's -X (so a child on top leans "back").
    """
    x = np.asarray(face.normal, dtype=float)
    z = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.5 else np.array([-1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def rotation_about_x(quarter_turns: int) -> np.ndarray:
    """Rotation by ``quarter_turns * 90`` degrees about X, exactly (entries in {-1, 0, 1})."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][quarter_turns % 4]
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
