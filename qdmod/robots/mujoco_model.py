"""One MuJoCo model (MJCF) per robot on its terrain, from a :class:`Realisation`.

The same genome realises the same robot as in PyBullet (:mod:`qdmod.robots.builder`):

* one MuJoCo body per *piece* of the collision plan (:func:`qdmod.robots.collision.plan`),
  nested as the pieces hang from each other: the base piece has a free joint, a
  servo's hinge piece a hinge about its joint frame's +Z, and the other pieces of a
  rigid group no joint (MuJoCo welds a body without joints to its parent, as PyBullet's
  fixed joints do). So a robot has the degrees of freedom of its links (six for the
  base, one per realised servo), and every collision filter of the plan is a body pair;
* each body's geoms are its piece's boxes merged where they share a whole face
  (:func:`qdmod.robots.builder.shape_key`, the very boxes of PyBullet's compound shape);
  its mass, centre of mass, principal axes and moments are the piece's
  (``builder._inertial``), written as the body's ``<inertial>`` (geoms add none);
* hinges are limited to ``+-JOINT_LIMIT`` (MuJoCo's soft limit constraint, default
  ``solreflimit``/``solimplimit``) and carry the physics' armature; a ``<position>``
  actuator per servo with ``kp = servo_gain * servo_kv``, ``kv = servo_kv`` and a
  force range of ``+-max_torque`` (see :class:`~qdmod.robots.mujoco_physics.MujocoPhysics`);
* self-collision: MuJoCo's parent filtering is off (``<flag filterparent="disable"/>``)
  and exactly the plan's disabled piece pairs are excluded (``<exclude>``), so every pair of
  modules collides except those in contact by construction (and those that can never
  touch, or never move relative to each other, as in PyBullet);
* the terrain is an infinite plane at :attr:`Terrain.plane_height` and the static boxes
  of :meth:`Terrain.boxes`, all in the world body;
* every geom has the physics' friction, ``condim``, ``solref`` and ``solimp`` (with
  MuJoCo's default torsional and rolling coefficients, 0.005 and 0.0001, which only
  ``condim`` 4 and 6 use); margin and gap 0. Every option qdmod relies on is written
  explicitly, MuJoCo's defaults included.

Numbers are written with 17 significant digits, so the model holds exactly the
floats qdmod computed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from qdmod.robots.builder import _inertial, shape_key, spawn_frame
from qdmod.robots.collision import MODULE_PAIRS, CollisionPlan, Piece, plan
from qdmod.robots.geometry import GRID, Frame, Realisation
from qdmod.robots.modules import JOINT_LIMIT
from qdmod.robots.mujoco_physics import MujocoPhysics, require_mujoco
from qdmod.robots.simulation import GRAVITY
from qdmod.robots.terrains import Terrain

if TYPE_CHECKING:
    import mujoco


def _num(*values: float) -> str:
    """Numbers as MJCF text, exactly (17 significant digits)."""
    return " ".join(format(float(v), ".17g") for v in values)


def _quat(frame: Frame) -> str:
    """The frame's rotation as an MJCF quaternion (w x y z)."""
    x, y, z, w = frame.quaternion()
    return _num(w, x, y, z)


def body_name(piece: int) -> str:
    """The MuJoCo body name of piece ``piece`` of the collision plan."""
    return f"piece{piece}"


def joint_name(joint: int) -> str:
    """The MuJoCo joint (and actuator) name of servo joint ``joint``."""
    return f"servo{joint}"


def terrain_mjcf(terrain: Terrain) -> str:
    """The terrain's geoms (for the world body): a plane and its static boxes.

    They take the model's geom defaults (friction, ``condim``, ``solref``, ``solimp``).
    """
    lines = [f'<geom name="ground" type="plane" size="0 0 1" '
             f'pos="0 0 {_num(terrain.plane_height)}"/>']
    for i, box in enumerate(terrain.boxes()):
        half = box.yaw / 2
        lines.append(f'<geom name="terrain{i}" type="box" size="{_num(*box.half_extents)}" '
                     f'pos="{_num(*box.center)}" '
                     f'quat="{_num(math.cos(half), 0.0, 0.0, math.sin(half))}"/>')
    return "\n".join(lines)


def _piece_geoms(piece: Piece) -> list[str]:
    """The piece's merged boxes as geoms in its body frame."""
    out = []
    for lo, hi in shape_key(piece):
        low = np.array(lo, dtype=np.float64) * GRID
        high = np.array(hi, dtype=np.float64) * GRID
        out.append(f'<geom type="box" size="{_num(*((high - low) / 2))}" '
                   f'pos="{_num(*((high + low) / 2))}"/>')
    return out


@dataclass(frozen=True)
class RobotModel:
    """A robot's MJCF and how its pieces map to MuJoCo names.

    Attributes
    ----------
    xml : str
        The whole model: options, terrain, robot, actuators, exclusions.
    plan : CollisionPlan
        The robot's pieces and disabled pairs (the ``<exclude>`` pairs).
    joints : tuple of str
        The hinge (and actuator) names, in joint order.
    """

    xml: str
    plan: CollisionPlan
    joints: tuple[str, ...]


def robot_mjcf(realisation: Realisation, offset: np.ndarray, physics: MujocoPhysics,
               terrain_xml: str, heading: float = 0.0) -> RobotModel:
    """The MJCF of one robot at its spawn pose on a terrain.

    Parameters
    ----------
    realisation : Realisation
        What to build, in the robot frame.
    offset : numpy.ndarray
        ``(3,)`` translation from the robot frame to the world (the spawn point).
    physics : MujocoPhysics
    terrain_xml : str
        The terrain's geoms (:func:`terrain_mjcf`).
    heading : float
        Turn (rad) of the robot about the vertical through ``offset``.

    Returns
    -------
    RobotModel
    """
    layout = plan(realisation, MODULE_PAIRS)
    pieces = layout.pieces
    kids: dict[int, list[int]] = {q.index: [] for q in pieces}
    for q in pieces[1:]:
        kids[cast(int, q.parent)].append(q.index)
    joint_of = {piece: k for k, piece in enumerate(layout.joint_pieces)}
    lines: list[str] = []

    def body(index: int, frame: Frame, depth: int) -> None:
        piece = pieces[index]
        mass, com, axes, moments = _inertial(piece)
        x, y, z, w = axes
        pad = "  " * depth
        lines.append(f'{pad}<body name="{body_name(index)}" pos="{_num(*frame.position)}" '
                     f'quat="{_quat(frame)}">')
        if index == 0:
            lines.append(f"{pad}  <freejoint/>")
        elif piece.revolute:
            lines.append(f'{pad}  <joint name="{joint_name(joint_of[index])}" type="hinge" '
                         f'axis="0 0 1"/>')
        lines.append(f'{pad}  <inertial pos="{_num(*com)}" quat="{_num(w, x, y, z)}" '
                     f'mass="{_num(mass)}" diaginertia="{_num(*moments)}"/>')
        lines.extend(f"{pad}  {g}" for g in _piece_geoms(piece))
        for child in kids[index]:
            body(child, piece.frame.inverse().compose(pieces[child].frame), depth + 1)
        lines.append(f"{pad}</body>")

    body(0, spawn_frame(offset, heading).compose(pieces[0].frame), 2)
    joints = tuple(joint_name(k) for k in range(len(layout.joint_pieces)))
    p = physics
    actuators = [f'<position name="{j}" joint="{j}" kp="{_num(p.servo_kp)}" '
                 f'kv="{_num(p.servo_kv)}" forcelimited="true" '
                 f'forcerange="{_num(-p.max_torque, p.max_torque)}" ctrllimited="false"/>'
                 for j in joints]
    excludes = [f'<exclude body1="{body_name(a)}" body2="{body_name(b)}"/>'
                for a, b in layout.disabled]
    xml = "\n".join([
        '<mujoco model="qdmod-robot">',
        '<compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'<option timestep="{_num(p.timestep)}" gravity="0 0 {_num(GRAVITY)}" '
        f'integrator="{p.integrator}" solver="{p.solver}" iterations="{p.iterations}" '
        f'ls_iterations="{p.ls_iterations}" tolerance="{_num(p.tolerance)}" '
        f'cone="{p.cone}" impratio="1" noslip_iterations="0">',
        '  <flag filterparent="disable"/>',
        "</option>",
        "<default>",
        f'  <geom condim="{p.condim}" '
        f'friction="{_num(p.friction, p.torsional_friction, p.rolling_friction)}" '
        f'solref="{_num(*p.solref)}" solimp="{_num(*p.solimp)}" margin="0" gap="0" '
        f'contype="1" conaffinity="1"/>',
        f'  <joint armature="{_num(p.armature)}" damping="0" frictionloss="0" '
        f'limited="true" range="{_num(-JOINT_LIMIT, JOINT_LIMIT)}" '
        f'solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>',
        "</default>",
        "<worldbody>",
        terrain_xml,
        *lines,
        "</worldbody>",
        "<actuator>", *actuators, "</actuator>",
        "<contact>", *excludes, "</contact>",
        "</mujoco>",
    ])
    return RobotModel(xml, layout, joints)


def compile_model(xml: str) -> mujoco.MjModel:
    """MuJoCo's model of ``xml``.

    Raises
    ------
    ValueError
        With MuJoCo's message, if MuJoCo rejects the model.
    """
    mj: Any = require_mujoco()
    return mj.MjModel.from_xml_string(xml)


def excluded_pairs(model: mujoco.MjModel) -> set[tuple[int, int]]:
    """The piece pairs ``(a, b)``, ``a < b``, whose contacts ``model`` excludes."""
    mj: Any = require_mujoco()
    out = set()
    for signature in np.asarray(model.exclude_signature).tolist():
        pair = []
        for body in (signature >> 16, signature & 0xFFFF):
            name = mj.mj_id2name(model, mj.mjtObj.mjOBJ_BODY, body)
            pair.append(int(name.removeprefix("piece")))
        out.add((min(pair), max(pair)))
    return out
