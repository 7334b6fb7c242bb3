"""One PyBullet multibody per robot, from a :class:`~qdmod.robots.geometry.Realisation`.

Physics of a built robot
------------------------
* One PyBullet link per *piece* of a rigid group (:mod:`qdmod.robots.collision`): the
  base's Rects, each servo's base box, each servo's hinge piece (its moving box and
  what may share its collision filter) and rest piece. Pieces of one group are joined
  by fixed joints, which add no degree of freedom. Each piece has one compound
  collision shape: its boxes in its frame, merged where they share a whole face (the
  same solid, fewer contact points; :func:`~qdmod.robots.geometry.merge_boxes`).
  Compound shapes are cached per PyBullet client (:class:`ShapeCache`): a distinct
  shape is made once per client, and so once per process for a World that lives as
  long as the process.
* Mass properties come from the boxes (:func:`~qdmod.robots.geometry.mass_properties`):
  each piece gets its total mass, its centre of mass through the inertial frame
  position, the principal axes of its compound inertia tensor through the inertial
  frame orientation, and the principal moments through
  ``changeDynamics(localInertiaDiagonal)``. PyBullet's own estimate for a compound
  shape (the inertia of its bounding box) is never used.
* Servo joints are revolute about the joint frame's +Z. Their limits of
  ``+-JOINT_LIMIT`` are physical joint-limit constraints (``changeDynamics``
  ``jointLowerLimit``/``jointUpperLimit``; ``createMultiBody`` of PyBullet 3.2 has no
  limit argument), so a push beyond them stops at the limit (and PyBullet clamps
  position targets to them too). The position motors have
  ``MAX_TORQUE`` and a velocity clamp of ``MAX_VELOCITY``; the clamp is set once per
  joint here and kept by the per-step ``setJointMotorControlArray`` calls.
* Lateral friction ``FRICTION`` on every link, the base included, and the physics'
  rolling friction (:attr:`qdmod.robots.physics.Physics.rolling_friction`). Bullet multiplies the
  friction of the two bodies in contact, so robot on terrain gets ``0.9 * 0.9``.
* Self-collision (``URDF_USE_SELF_COLLISION_INCLUDE_PARENT``) between every pair of
  pieces except the plan's disabled pairs, each turned off with
  ``setCollisionFilterPair``: the pairs in contact by construction, the pairs inside a
  rigid group and the pairs that can never touch. The legacy mode builds one link per
  rigid group with ``URDF_USE_SELF_COLLISION`` (no link collides with its parent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from qdmod.optional import optional_import

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p

from qdmod.errors import SimulatorError
from qdmod.robots.collision import MODULE_PAIRS, CollisionPlan, Piece, plan
from qdmod.robots.geometry import (
    GRID,
    MAX_LINK_BOXES,
    Frame,
    Realisation,
    mass_properties,
    matrix_to_quaternion,
    merge_boxes,
)
from qdmod.robots.modules import FRICTION, JOINT_LIMIT, MAX_TORQUE, MAX_VELOCITY
from qdmod.robots.small_linalg import eigh3

#: Force (N m) the joint-limit constraint may apply; far above what the servos produce.
JOINT_LIMIT_FORCE = 1000.0
ShapeKey = tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]


def shape_key(piece: Piece) -> ShapeKey:
    """The cache key of a piece's collision shape: its merged boxes on the grid."""
    return tuple(merge_boxes(piece.local_boxes()))


class ShapeCache:
    """Compound collision shapes of one PyBullet client, keyed by their boxes.

    A shape is made from its key alone (the merged boxes on the grid), so it never
    depends on which robot needed it first. PyBullet cannot delete a shape that a body
    has used, even after the body is removed: the cache lives until the client is
    reset (see :meth:`qdmod.robots.simulation.World.rebuild`).

    Parameters
    ----------
    client : int
        PyBullet physics client id.
    """

    def __init__(self, client: int) -> None:
        self.client = client
        self._shapes: dict[ShapeKey, int] = {}
        #: Number of shapes made so far.
        self.created = 0

    def __len__(self) -> int:
        """The number of shapes made so far."""
        return len(self._shapes)

    def get(self, key: ShapeKey) -> int:
        """The shape id for ``key``, made on first use."""
        shape = self._shapes.get(key)
        if shape is None:
            if not 0 < len(key) <= MAX_LINK_BOXES:
                raise ValueError(f"a link needs {len(key)} collision boxes; PyBullet "
                                 f"compound shapes hold 1 to {MAX_LINK_BOXES}")
            lo = np.array([c[0] for c in key], dtype=np.float64) * GRID
            hi = np.array([c[1] for c in key], dtype=np.float64) * GRID
            shape = p.createCollisionShapeArray(
                [p.GEOM_BOX] * len(key),
                halfExtents=((hi - lo) / 2).tolist(),
                collisionFramePositions=((hi + lo) / 2).tolist(),
                physicsClientId=self.client,
            )
            if shape < 0:
                raise SimulatorError(f"PyBullet could not create a collision shape for {key}")
            self._shapes[key] = shape
            self.created += 1
        return shape


def _inertial(piece: Piece) -> tuple[float, np.ndarray, tuple[float, ...], np.ndarray]:
    """Mass, CoM and principal-axes quaternion (piece frame), principal moments.

    The principal axes come from :func:`~qdmod.robots.small_linalg.eigh3` (moments
    ascending, a right-handed frame), not LAPACK, so they are the same on every CPU.
    """
    mass, com, tensor = mass_properties(piece.local_boxes())
    moments, axes = eigh3(tensor)
    return mass, com, matrix_to_quaternion(axes), moments


#: Colours of the visual shapes by box part (RGBA).
COLOURS = {"rect": (0.2, 0.4, 0.8, 1.0), "servo_base": (0.9, 0.5, 0.1, 1.0),
           "servo_moving": (0.95, 0.75, 0.2, 1.0), "merged": (0.5, 0.5, 0.55, 1.0)}


def _visual(client: int, piece: Piece) -> int:
    """A visual shape of the piece's boxes, coloured by part.

    The boxes are merged, in grey, when a piece has more boxes than a compound shape
    holds.
    """
    boxes = piece.local_boxes()
    if len(boxes) <= MAX_LINK_BOXES:
        half = [h.tolist() for _, h, _ in boxes]
        centres = [f.position.tolist() for f, _, _ in boxes]
        turns = [list(f.quaternion()) for f, _, _ in boxes]
        colours = [COLOURS[b.part] for b in piece.boxes]
    else:
        merged = np.array(merge_boxes(boxes), dtype=np.float64) * GRID  # (n, 2, 3)
        half = ((merged[:, 1] - merged[:, 0]) / 2).tolist()
        centres = ((merged[:, 1] + merged[:, 0]) / 2).tolist()
        turns = [[0.0, 0.0, 0.0, 1.0]] * len(half)
        colours = [COLOURS["merged"]] * len(half)
    shape: int = p.createVisualShapeArray([p.GEOM_BOX] * len(half), halfExtents=half,
                                          visualFramePositions=centres,
                                          visualFrameOrientations=turns,
                                          rgbaColors=[list(c) for c in colours],
                                          physicsClientId=client)
    return shape


@dataclass(frozen=True)
class BuiltRobot:
    """A robot's multibody and how its pieces map to PyBullet.

    Attributes
    ----------
    body : int
        The body unique id.
    plan : CollisionPlan
        Its pieces and disabled collision pairs.
    joints : tuple of int
        PyBullet joint index of each servo, in joint order.
    group_links : tuple of int
        PyBullet link index of each rigid group's frame (-1 for the base).
    """

    body: int
    plan: CollisionPlan
    joints: tuple[int, ...]
    group_links: tuple[int, ...]


def build(client: int, realisation: Realisation, offset: np.ndarray, cache: ShapeCache,
          visuals: bool = False, self_collision: str = MODULE_PAIRS,
          layout: CollisionPlan | None = None, friction_anchors: bool = False,
          position_gain: float = 0.1, rolling_friction: float = 0.0,
          base_friction: float | None = None,
          heading: float = 0.0) -> BuiltRobot:
    """Creates the robot's multibody.

    Parameters
    ----------
    client : int
        PyBullet physics client id.
    realisation : Realisation
        What to build, in the robot frame.
    offset : numpy.ndarray
        ``(3,)`` translation from the robot frame to the world (the terrain's spawn).
    cache : ShapeCache
        The client's shape cache.
    visuals : bool
        Also give the links coloured visual shapes (for rendering; off for speed).
    self_collision : str
        A mode of :data:`~qdmod.robots.collision.SELF_COLLISION_MODES`.
    layout : CollisionPlan, optional
        The pieces and filter to build (default: ``plan(realisation, self_collision)``).
    friction_anchors : bool
        Give every link Bullet's friction anchors (``changeDynamics(frictionAnchor=1)``):
        a sticking contact then corrects its tangential drift, as contact ERP corrects
        penetration, instead of letting unconverged friction creep.
    position_gain : float
        The servos' ``positionGain`` (see :attr:`qdmod.robots.physics.Physics.servo_gain`).
    rolling_friction : float
        Every link's ``rollingFriction`` (m; see
        :attr:`qdmod.robots.physics.Physics.rolling_friction`).
    base_friction : float, optional
        The root link's lateral friction (default: ``FRICTION``, as every link; see
        :attr:`qdmod.robots.physics.Physics.base_friction`).
    heading : float
        Turn (rad) of the whole robot about the vertical axis through ``offset``
        (:mod:`qdmod.robots.starts`).

    Returns
    -------
    BuiltRobot
    """
    if layout is None:
        layout = plan(realisation, self_collision)
    pieces = layout.pieces
    shapes = [cache.get(shape_key(piece)) for piece in pieces]
    inertials = [_inertial(piece) for piece in pieces]
    vis = [_visual(client, piece) if visuals else -1 for piece in pieces]
    base_mass, base_com, base_q, _ = inertials[0]
    world = spawn_frame(offset, heading).compose(pieces[0].frame)
    # every piece past the base has a parent
    relative = [pieces[cast(int, q.parent)].frame.inverse().compose(q.frame)
                for q in pieces[1:]]
    body = p.createMultiBody(
        baseMass=base_mass,
        baseCollisionShapeIndex=shapes[0],
        baseVisualShapeIndex=vis[0],
        basePosition=world.position.tolist(),
        baseOrientation=list(world.quaternion()),
        baseInertialFramePosition=base_com.tolist(),
        baseInertialFrameOrientation=list(base_q),
        linkMasses=[i[0] for i in inertials[1:]],
        linkCollisionShapeIndices=shapes[1:],
        linkVisualShapeIndices=vis[1:],
        linkPositions=[f.position.tolist() for f in relative],
        linkOrientations=[list(f.quaternion()) for f in relative],
        linkInertialFramePositions=[i[1].tolist() for i in inertials[1:]],
        linkInertialFrameOrientations=[list(i[2]) for i in inertials[1:]],
        linkParentIndices=[q.parent for q in pieces[1:]],  # 0 = base, i = link i - 1
        linkJointTypes=[p.JOINT_REVOLUTE if q.revolute else p.JOINT_FIXED
                        for q in pieces[1:]],
        linkJointAxis=[[0.0, 0.0, 1.0]] * (len(pieces) - 1),
        flags=layout.pybullet_flags,
        physicsClientId=client,
    )
    if body < 0:
        raise SimulatorError("PyBullet could not create the robot's multibody")
    for i, (_, _, _, moments) in enumerate(inertials):
        friction = FRICTION if i > 0 or base_friction is None else base_friction
        p.changeDynamics(body, i - 1, lateralFriction=friction,
                         localInertiaDiagonal=moments.tolist(),
                         frictionAnchor=int(friction_anchors),
                         rollingFriction=rolling_friction, physicsClientId=client)
    joints = tuple(q - 1 for q in layout.joint_pieces)
    for j in joints:
        p.changeDynamics(body, j, jointLowerLimit=-JOINT_LIMIT, jointUpperLimit=JOINT_LIMIT,
                         jointLimitForce=JOINT_LIMIT_FORCE, physicsClientId=client)
        p.setJointMotorControl2(body, j, p.POSITION_CONTROL, targetPosition=0.0,
                                force=MAX_TORQUE, maxVelocity=MAX_VELOCITY,
                                positionGain=position_gain, physicsClientId=client)
    for a, b in layout.disabled:
        p.setCollisionFilterPair(body, body, a - 1, b - 1, 0, physicsClientId=client)
    return BuiltRobot(body, layout, joints, tuple(q - 1 for q in layout.group_pieces))


def spawn_frame(offset: np.ndarray, heading: float = 0.0) -> Frame:
    """The robot frame in the world: turned by ``heading`` (rad) about +Z, then moved.

    ``offset`` ``(3,)`` is the move; the frame is exactly a translation when ``heading``
    is 0.
    """
    if heading == 0.0:
        return Frame.translation(offset)
    c, s = math.cos(heading), math.sin(heading)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Frame(turn, np.asarray(offset, dtype=float))


def world_boxes(realisation: Realisation, offset: np.ndarray, heading: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The realised boxes in the world at the spawn pose (:func:`spawn_frame`).

    Returns
    -------
    tuple of numpy.ndarray
        ``(n, 3)`` centres, ``(n, 3, 3)`` rotations and ``(n, 3)`` half extents, as
        :meth:`qdmod.robots.terrains.Terrain.spawn_lift` takes them.
    """
    frame = spawn_frame(offset, heading)
    placed = [frame.compose(box.frame) for box in realisation.boxes]
    return (np.array([f.position for f in placed], dtype=float).reshape(-1, 3),
            np.array([f.rotation for f in placed], dtype=float).reshape(-1, 3, 3),
            np.array([box.half_extents for box in realisation.boxes],
                     dtype=float).reshape(-1, 3))


def forget_filters(client: int, built: BuiltRobot) -> None:
    """Turns the robot's disabled collision pairs back on, once it is removed.

    PyBullet keeps collision-filter rules by body id and link indices after the body is
    gone, and gives the next body the same id: without this, the next robot would
    inherit the rules.
    """
    for a, b in built.plan.disabled:
        p.setCollisionFilterPair(built.body, built.body, a - 1, b - 1, 1,
                                 physicsClientId=client)
