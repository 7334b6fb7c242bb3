"""Terrains of the locomotion benchmark, built from primitive static shapes.

Every terrain is a frozen dataclass whose fields are its dimensions (metres), with
defaults that make it hard for a robot of up to 20 modules (0.061 m each) but not
impossible. A terrain is made of one infinite plane and static boxes, built once per
PyBullet client by :meth:`Terrain.build`; nothing is rebuilt between evaluations.
Every terrain body gets lateral friction :data:`~qdmod.robots.modules.FRICTION`.

The robot spawns at the origin with the bottom of its root Rect on the surface
(:attr:`Terrain.spawn_height`); a robot that would spawn inside a box rising above that
surface (a ripple's ring, the wall, when they are placed near the start) is raised to
rest on it instead (:meth:`Terrain.spawn_lift`) and settles in the warm-up. The *terrain
area* is the square ``|x|, |y| <= extent`` between ``floor - FALL_MARGIN`` and ``top +
FLY_MARGIN``; a root outside it has left the terrain (see
:mod:`qdmod.robots.simulation`).

Kinds
-----
``flat``
    The plane ``z = 0``.
``wall``
    The robot starts on a raised square platform (half side ``platform_half_size``,
    top ``platform_height`` above the ground). Around it runs a ditch ``ditch_width``
    wide whose floor lies ``ditch_depth`` below the ground; then flat ground, and one
    wide wall: a square ring ``wall_thickness`` thick and ``wall_height`` high whose
    inner side is ``wall_distance`` from the centre. Beyond the wall, flat ground to the
    edge of the area.
``ripple``
    Flat ground with ``rings`` thin concentric circular walls around the start: ring
    ``i`` (from 0) has centre-line radius ``first_radius + i * spacing``, height
    ``first_height + i * height_step`` and thickness ``thickness``; each circle is a
    closed polygon of boxes about ``segment_length`` long (at least 16 per ring).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any

import numpy as np

from qdmod.checks import check_int
from qdmod.optional import optional_import
from qdmod.registry import Registry

with optional_import("pybullet", extra="robots", purpose="the modular-robot benchmark"):
    import pybullet as p

from qdmod.robots.modules import FRICTION

#: How far below the lowest surface a root may go before it has fallen through (m).
FALL_MARGIN = 0.5
#: How far above the highest surface a root may go before it has flown off (m).
FLY_MARGIN = 5.0


#: Gap (m) left under a robot raised onto a terrain box at its spawn.
SPAWN_CLEARANCE = 0.001


@dataclass(frozen=True)
class StaticBox:
    """A static box of a terrain: centre, half extents and yaw (rad) about +Z."""

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class Terrain:
    """Base class: a ground plane and static boxes.

    Attributes
    ----------
    extent : float
        Half side of the square terrain area (m).
    """

    extent: float = 25.0

    #: Registry name of the kind.
    kind = "terrain"

    def __post_init__(self) -> None:
        """Checks that every dimension is a finite, non-negative number."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"terrain {self.kind!r}: {f.name} must be a number, "
                                 f"got {value!r}")
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"terrain {self.kind!r}: {f.name} = {value} must be "
                                 "finite and non-negative")

    @property
    def plane_height(self) -> float:
        """Height of the infinite ground plane (m)."""
        return 0.0

    def boxes(self) -> list[StaticBox]:
        """The static boxes on the plane."""
        return []

    @property
    def spawn_height(self) -> float:
        """Height of the surface the robot spawns on (m)."""
        return 0.0

    @property
    def floor(self) -> float:
        """Lowest surface height (m)."""
        return self.plane_height

    @cached_property
    def top(self) -> float:
        """Highest surface height (m)."""
        return max([self.plane_height] + [b.center[2] + b.half_extents[2]
                                          for b in self.boxes()])

    def spawn_offset(self) -> np.ndarray:
        """``(3,)`` translation from the robot frame (ground ``z = 0``) to the world."""
        return np.array([0.0, 0.0, self.spawn_height])

    @cached_property
    def _raised_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The boxes that rise above the spawn surface, as arrays.

        Their xy centres ``(m, 2)``, xy axes ``(m, 2, 2)`` (rows), xy half extents
        ``(m, 2)`` and tops ``(m,)``.
        """
        raised = [b for b in self.boxes()
                  if b.center[2] + b.half_extents[2] > self.spawn_height]
        centres = np.array([b.center[:2] for b in raised], dtype=float).reshape(-1, 2)
        c = np.array([math.cos(b.yaw) for b in raised])
        s = np.array([math.sin(b.yaw) for b in raised])
        axes = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], 1).reshape(-1, 2, 2)
        halves = np.array([b.half_extents[:2] for b in raised], dtype=float).reshape(-1, 2)
        tops = np.array([b.center[2] + b.half_extents[2] for b in raised], dtype=float)
        return centres, axes, halves, tops

    @property
    def rises_above_spawn(self) -> bool:
        """Whether a box of the terrain rises above the spawn surface.

        A robot may then need :meth:`spawn_lift`; False on flat ground.
        """
        return bool(len(self._raised_boxes[3]))

    def spawn_lift(self, centres: np.ndarray, rotations: np.ndarray,
                   half_extents: np.ndarray) -> float:
        """How far (m) to raise a robot spawned with these boxes to clear the terrain.

        A robot spawns with its lowest box on the spawn surface. Where a terrain box
        (a ripple's ring, the wall) rises above that surface under one of the robot's
        boxes, the robot is raised to rest on top of it, plus :data:`SPAWN_CLEARANCE`,
        and settles in the warm-up; elsewhere it is not raised (0). The boxes overlap
        when their footprints on the ground do (a separating-axis test on the exact
        footprints) and the terrain box's top is above the robot box's bottom.

        Parameters
        ----------
        centres, rotations, half_extents : numpy.ndarray
            The robot's boxes in the world at its spawn pose: ``(n, 3)`` centres,
            ``(n, 3, 3)`` rotations (columns: the box's axes), ``(n, 3)`` half sizes.
        """
        t_centres, t_axes, t_halves, tops = self._raised_boxes
        if not len(tops) or not len(centres):
            return 0.0
        r = np.asarray(rotations, dtype=float)
        h = np.asarray(half_extents, dtype=float)
        bottoms = centres[:, 2] - (h[:, 0] * np.abs(r[:, 2, 0]) + h[:, 1] * np.abs(r[:, 2, 1])
                                   + h[:, 2] * np.abs(r[:, 2, 2]))
        # Candidate separating axes: the terrain box's two, and the normals of the
        # robot box's footprint edges (its axes projected on the ground, turned by 90°).
        robot_axes = np.stack([-r[:, 1, :], r[:, 0, :]], -1)          # (n, 3, 2)
        norms = np.hypot(robot_axes[..., 0], robot_axes[..., 1])[..., None]
        # an axis standing vertical has no footprint edge: test along x instead
        robot_axes = np.where(norms > 1e-12, robot_axes / np.where(norms > 1e-12, norms, 1.0),
                              np.array([1.0, 0.0]))
        n, m = len(centres), len(tops)
        axes = np.concatenate([np.broadcast_to(t_axes[None], (n, m, 2, 2)),
                               np.broadcast_to(robot_axes[:, None], (n, m, 3, 2))], 2)
        ax, ay = axes[..., 0], axes[..., 1]                            # (n, m, 5)
        delta = centres[:, None, :2] - t_centres[None]                 # (n, m, 2)
        gap = np.abs(delta[..., 0:1] * ax + delta[..., 1:2] * ay)
        robot_reach = (h[:, None, None, 0] * np.abs(r[:, None, None, 0, 0] * ax
                                                    + r[:, None, None, 1, 0] * ay)
                       + h[:, None, None, 1] * np.abs(r[:, None, None, 0, 1] * ax
                                                      + r[:, None, None, 1, 1] * ay)
                       + h[:, None, None, 2] * np.abs(r[:, None, None, 0, 2] * ax
                                                      + r[:, None, None, 1, 2] * ay))
        ta = t_axes[None, :, None]                                     # (1, m, 1, 2, 2)
        terrain_reach = (t_halves[None, :, None, 0] * np.abs(ta[..., 0, 0] * ax
                                                             + ta[..., 0, 1] * ay)
                         + t_halves[None, :, None, 1] * np.abs(ta[..., 1, 0] * ax
                                                               + ta[..., 1, 1] * ay))
        overlap = np.all(gap < robot_reach + terrain_reach, axis=2)   # (n, m)
        needed = np.where(overlap, tops[None] - bottoms[:, None], 0.0)
        lift = float(needed.max())
        return lift + SPAWN_CLEARANCE if lift > 0 else 0.0

    def contains(self, position: Sequence[float] | np.ndarray) -> bool:
        """Whether a point ``(3,)`` lies within the terrain area."""
        x, y, z = position
        return bool(abs(x) <= self.extent and abs(y) <= self.extent
                    and self.floor - FALL_MARGIN <= z <= self.top + FLY_MARGIN)

    def params(self) -> dict[str, float]:
        """The dimensions, by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def body_groups(self) -> list[list[StaticBox]]:
        """The boxes grouped into static bodies (compound shapes of at most 16 boxes).

        One box per body by default; kinds with many small boxes group neighbours.
        """
        return [[box] for box in self.boxes()]

    def build(self, client: int) -> list[int]:
        """Creates the terrain's static bodies in ``client``; returns their ids.

        Bodies are static rigid bodies (``useMaximalCoordinates``): an idle static
        multibody costs about four times more per step.
        """
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
        bodies = [p.createMultiBody(0.0, plane, -1, [0.0, 0.0, self.plane_height],
                                    useMaximalCoordinates=True, physicsClientId=client)]
        for group in self.body_groups():
            shape = p.createCollisionShapeArray(
                [p.GEOM_BOX] * len(group),
                halfExtents=[list(b.half_extents) for b in group],
                collisionFramePositions=[list(b.center) for b in group],
                collisionFrameOrientations=[p.getQuaternionFromEuler([0.0, 0.0, b.yaw])
                                            for b in group],
                physicsClientId=client)
            bodies.append(p.createMultiBody(0.0, shape, -1, [0.0, 0.0, 0.0],
                                            useMaximalCoordinates=True,
                                            physicsClientId=client))
        for body in bodies:
            p.changeDynamics(body, -1, lateralFriction=FRICTION, physicsClientId=client)
        return bodies


@dataclass(frozen=True)
class FlatTerrain(Terrain):
    """The plane ``z = 0``."""

    kind = "flat"


def _square_ring(inner: float, outer: float, z_low: float, z_high: float) -> list[StaticBox]:
    """Four boxes covering ``inner <= max(|x|, |y|) <= outer`` between two heights."""
    hz = (z_high - z_low) / 2
    zc = (z_high + z_low) / 2
    half_width = (outer - inner) / 2
    mid = (outer + inner) / 2
    return [
        StaticBox((0.0, mid, zc), (outer, half_width, hz)),
        StaticBox((0.0, -mid, zc), (outer, half_width, hz)),
        StaticBox((mid, 0.0, zc), (half_width, inner, hz)),
        StaticBox((-mid, 0.0, zc), (half_width, inner, hz)),
    ]


@dataclass(frozen=True)
class WallTerrain(Terrain):
    """A raised start platform, a ditch around it, then one wide wall (see module doc)."""

    platform_half_size: float = 0.5
    platform_height: float = 0.04
    ditch_width: float = 0.2
    ditch_depth: float = 0.06
    wall_distance: float = 1.0
    wall_thickness: float = 0.4
    wall_height: float = 0.08

    kind = "wall"

    def __post_init__(self) -> None:
        """Checks the dimensions, and that platform, ditch and wall fit in order in the extent."""
        super().__post_init__()
        outer_ditch = self.platform_half_size + self.ditch_width
        if not (0 < self.platform_half_size < outer_ditch <= self.wall_distance
                < self.wall_distance + self.wall_thickness < self.extent):
            raise ValueError("terrain 'wall': need 0 < platform_half_size < platform_half_size"
                             " + ditch_width <= wall_distance < wall_distance + "
                             "wall_thickness < extent")
        if self.ditch_depth <= 0 or self.wall_height <= 0:
            raise ValueError("terrain 'wall': ditch_depth and wall_height must be positive")

    @property
    def plane_height(self) -> float:
        """The ditch floor."""
        return -self.ditch_depth

    @property
    def spawn_height(self) -> float:
        """The platform top."""
        return self.platform_height

    def boxes(self) -> list[StaticBox]:
        """Platform, ground beyond the ditch, wall."""
        d, hp = self.ditch_depth, self.platform_height
        platform = StaticBox((0.0, 0.0, (hp - d) / 2),
                             (self.platform_half_size, self.platform_half_size, (hp + d) / 2))
        ground = _square_ring(self.platform_half_size + self.ditch_width, self.extent, -d, 0.0)
        wall = _square_ring(self.wall_distance, self.wall_distance + self.wall_thickness,
                            0.0, self.wall_height)
        return [platform, *ground, *wall]


@dataclass(frozen=True)
class RippleTerrain(Terrain):
    """Flat ground with concentric circular walls, each taller than the last."""

    rings: int = 5
    first_radius: float = 0.6
    spacing: float = 0.4
    first_height: float = 0.02
    height_step: float = 0.015
    thickness: float = 0.03
    segment_length: float = 0.1

    kind = "ripple"

    def __post_init__(self) -> None:
        """Checks the dimensions: rings of positive size, apart, and all within the extent."""
        object.__setattr__(self, "rings", check_int("terrain 'ripple': rings", self.rings, 1))
        super().__post_init__()
        if (self.first_radius <= self.thickness or self.spacing <= self.thickness
                or self.first_height <= 0 or self.segment_length <= 0
                or self.thickness <= 0):
            raise ValueError("terrain 'ripple': need first_radius > thickness, spacing > "
                             "thickness, and positive first_height, thickness, segment_length")
        if self.radius(int(self.rings) - 1) + self.thickness >= self.extent:
            raise ValueError("terrain 'ripple': the outermost ring lies beyond extent")

    def radius(self, ring: int) -> float:
        """Centre-line radius of ring ``ring`` (m)."""
        return self.first_radius + ring * self.spacing

    def height(self, ring: int) -> float:
        """Height of ring ``ring`` (m)."""
        return self.first_height + ring * self.height_step

    def arcs(self, ring: int) -> tuple[int, int]:
        """``(arcs, boxes per arc)`` of ring ``ring``.

        Boxes are about ``segment_length`` long at the centre line (at least 16 per
        ring); a ring is split into a multiple of four equal arcs of at most 16 boxes,
        each one static body.
        """
        n = max(16, math.ceil(2 * math.pi * self.radius(ring) / self.segment_length))
        arcs = 4 * math.ceil(n / 64)
        return arcs, math.ceil(n / arcs)

    def segments(self, ring: int) -> int:
        """Number of boxes of ring ``ring``."""
        arcs, per_arc = self.arcs(ring)
        return arcs * per_arc

    def _ring(self, ring: int) -> list[StaticBox]:
        r, h, t = self.radius(ring), self.height(ring), self.thickness
        n = self.segments(ring)
        # Long enough to close the polygon at its outer edge: no gaps at the corners.
        half_length = (r + t / 2) * math.tan(math.pi / n)
        out = []
        for k in range(n):
            angle = 2 * math.pi * (k + 0.5) / n - math.pi / 4
            out.append(StaticBox((r * math.cos(angle), r * math.sin(angle), h / 2),
                                 (t / 2, half_length, h / 2), angle))
        return out

    def boxes(self) -> list[StaticBox]:
        """The ring segments, ring by ring, counter-clockwise from -45 degrees."""
        return [box for ring in range(int(self.rings)) for box in self._ring(ring)]

    def body_groups(self) -> list[list[StaticBox]]:
        """Each ring in its arcs (see :meth:`arcs`).

        The first arc of every ring spans -45 to 45 degrees, so no arc's bounding box
        covers the start.
        """
        groups = []
        for ring in range(int(self.rings)):
            boxes = self._ring(ring)
            per_arc = self.arcs(ring)[1]
            groups += [boxes[i:i + per_arc] for i in range(0, len(boxes), per_arc)]
        return groups


#: The entry-point group a plugin package registers its terrains under.
ENTRY_POINT_GROUP = "qdmod.terrains"


def _adopt(kind: str, cls: Any) -> type[Terrain]:
    """A registered terrain: a Terrain subclass whose ``kind`` is its registered name."""
    if not (isinstance(cls, type) and issubclass(cls, Terrain)):
        raise TypeError(f"{cls!r} is not a subclass of qdmod.robots.terrains.Terrain")
    if cls.kind != kind:
        raise ValueError(f"terrain class {cls.__name__} has kind {cls.kind!r}, so it cannot "
                         f"be registered as {kind!r}")
    return cls


#: Terrain classes by kind (:class:`qdmod.registry.Registry`; ``TERRAINS["wall"]``).
TERRAINS: Registry[type[Terrain]] = Registry("terrain", ENTRY_POINT_GROUP, _adopt)
for _cls in (FlatTerrain, WallTerrain, RippleTerrain):
    TERRAINS.register(_cls.kind, _cls)


def register_terrain(cls: type[Terrain]) -> type[Terrain]:
    """Class decorator that registers a :class:`Terrain` subclass under its ``kind``."""
    TERRAINS.register(cls.kind, cls)
    return cls


def make_terrain(name: str | Terrain = "flat", **params: float) -> Terrain:
    """A terrain by kind name, with dimensions overriding the defaults.

    Parameters
    ----------
    name : str or Terrain
        "flat", "wall" or "ripple"; a Terrain is returned as is (``params`` must then
        be empty).
    **params : float
        Fields of the kind's class (see the module documentation).

    Raises
    ------
    ValueError
        Unknown kind, unknown parameter, or inconsistent dimensions.
    TypeError
        The ripple's ``rings`` is not an integer.
    """
    if isinstance(name, Terrain):
        if params:
            raise ValueError("give terrain parameters with a terrain name, not an instance")
        return name
    cls = TERRAINS.load(name)  # ValueError naming the valid terrains
    valid = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - valid)
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown} for terrain {name!r}; "
                         f"valid: {sorted(valid)}")
    return cls(**params)
