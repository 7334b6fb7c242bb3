"""One PyBullet multibody per robot, from a :class:`~qdmod.robots.geometry.Realisation`.

Physics of a built robot
------------------------
* One link per rigid group (:class:`~qdmod.robots.geometry.Link`): the base and one
  link per servo, each with one compound collision shape: the link's boxes in the link
  frame, merged where they share a whole face (the same solid, fewer contact points;
  :func:`~qdmod.robots.geometry.merge_boxes`). Compound shapes are cached per
  PyBullet client (:class:`ShapeCache`): a distinct link shape is made once per
  client, and so once per process for a World that lives as long as the process.
* Mass properties come from the boxes (:func:`~qdmod.robots.geometry.mass_properties`):
  each link gets its total mass, its centre of mass through the inertial frame position,
  the principal axes of its compound inertia tensor through the inertial frame
  orientation, and the principal moments through ``changeDynamics(localInertiaDiagonal)``.
  PyBullet's own estimate for a compound shape (the inertia of its bounding box) is
  never used.
* Servo joints are revolute about the joint frame's +Z. Their limits of
  ``+-JOINT_LIMIT`` are physical joint-limit constraints (``changeDynamics``
  ``jointLowerLimit``/``jointUpperLimit``; ``createMultiBody`` of PyBullet 3.2 has no
  limit argument), so a push beyond them stops at the limit (and PyBullet clamps
  position targets to them too). The position motors have
  ``MAX_TORQUE`` and a velocity clamp of ``MAX_VELOCITY``; the clamp is set once per
  joint here and kept by the per-step ``setJointMotorControlArray`` calls.
* Lateral friction ``FRICTION`` on every link, the base included. Bullet multiplies the
  friction of the two bodies in contact, so robot on terrain gets ``0.9 * 0.9``.
* Self-collision between all links except a link and its parent
  (``URDF_USE_SELF_COLLISION``); nothing else is filtered.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from qdmod.robots.geometry import (
    GRID,
    MAX_LINK_BOXES,
    Frame,
    Link,
    Realisation,
    mass_properties,
    matrix_to_quaternion,
)
from qdmod.robots.modules import FRICTION, JOINT_LIMIT, MAX_TORQUE, MAX_VELOCITY

#: Force (N m) the joint-limit constraint may apply; far above what the servos produce.
JOINT_LIMIT_FORCE = 1000.0
ShapeKey = tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]


def shape_key(link: Link) -> ShapeKey:
    """The cache key of a link's collision shape: its merged boxes on the grid."""
    return tuple(link.collision_boxes())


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
                raise RuntimeError(f"PyBullet could not create a collision shape for {key}")
            self._shapes[key] = shape
            self.created += 1
        return shape


def _inertial(link: Link) -> tuple[float, np.ndarray, tuple[float, ...], np.ndarray]:
    """Mass, CoM and principal-axes quaternion (link frame), principal moments."""
    mass, com, tensor = mass_properties(link.local_boxes())
    moments, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return mass, com, matrix_to_quaternion(axes), moments


#: Colours of the visual shapes by box part (RGBA).
COLOURS = {"rect": (0.2, 0.4, 0.8, 1.0), "servo_base": (0.9, 0.5, 0.1, 1.0),
           "servo_moving": (0.95, 0.75, 0.2, 1.0), "merged": (0.5, 0.5, 0.55, 1.0)}


def _visual(client: int, link: Link) -> int:
    """A visual shape of the link's boxes coloured by part (grey merged boxes when a
    link has more boxes than a compound shape holds)."""
    boxes = link.local_boxes()
    if len(boxes) <= MAX_LINK_BOXES:
        half = [h.tolist() for _, h, _ in boxes]
        centres = [f.position.tolist() for f, _, _ in boxes]
        turns = [list(f.quaternion()) for f, _, _ in boxes]
        colours = [COLOURS[b.part] for b in link.boxes]
    else:
        merged = np.array(link.collision_boxes(), dtype=np.float64) * GRID  # (n, 2, 3)
        half = ((merged[:, 1] - merged[:, 0]) / 2).tolist()
        centres = ((merged[:, 1] + merged[:, 0]) / 2).tolist()
        turns = [[0.0, 0.0, 0.0, 1.0]] * len(half)
        colours = [COLOURS["merged"]] * len(half)
    return p.createVisualShapeArray([p.GEOM_BOX] * len(half), halfExtents=half,
                                    visualFramePositions=centres,
                                    visualFrameOrientations=turns,
                                    rgbaColors=[list(c) for c in colours],
                                    physicsClientId=client)


def build(client: int, realisation: Realisation, offset: np.ndarray, cache: ShapeCache,
          visuals: bool = False) -> int:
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

    Returns
    -------
    int
        The body unique id.
    """
    links = realisation.links
    shapes = [cache.get(shape_key(link)) for link in links]
    inertials = [_inertial(link) for link in links]
    vis = [_visual(client, link) if visuals else -1 for link in links]
    base_mass, base_com, base_q, _ = inertials[0]
    world = Frame.translation(offset).compose(links[0].frame)
    relative = [links[link.parent].frame.inverse().compose(link.frame) for link in links[1:]]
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
        linkParentIndices=[link.parent for link in links[1:]],  # 0 = base, i = link i - 1
        linkJointTypes=[p.JOINT_REVOLUTE] * (len(links) - 1),
        linkJointAxis=[[0.0, 0.0, 1.0]] * (len(links) - 1),
        flags=p.URDF_USE_SELF_COLLISION,
        physicsClientId=client,
    )
    if body < 0:
        raise RuntimeError("PyBullet could not create the robot's multibody")
    for i, (_, _, _, moments) in enumerate(inertials):
        p.changeDynamics(body, i - 1, lateralFriction=FRICTION,
                         localInertiaDiagonal=moments.tolist(), physicsClientId=client)
    for j in range(len(links) - 1):
        p.changeDynamics(body, j, jointLowerLimit=-JOINT_LIMIT, jointUpperLimit=JOINT_LIMIT,
                         jointLimitForce=JOINT_LIMIT_FORCE, physicsClientId=client)
        p.setJointMotorControl2(body, j, p.POSITION_CONTROL, targetPosition=0.0,
                                force=MAX_TORQUE, maxVelocity=MAX_VELOCITY,
                                physicsClientId=client)
    return body
