"""The best robot in 3D: its boxes per link, the terrain, and its replayed gait.

Entities (under ``robot/``):

``robot/terrain``
    The terrain's static boxes and its ground plane as a thin slab, cut to a square of
    half side ``view`` metres around the start (the wall terrain's ground reaches 25 m).
``robot/links/<i>``
    One ``rr.Transform3D`` per link of the realisation (link 0 is the base), its world
    pose over the replay: position and quaternion as PyBullet computes them.
``robot/links/<i>/boxes``
    The link's boxes in the link frame (``Link.local_boxes()``). Rect boxes are blue,
    servo base boxes orange and servo moving boxes yellow (the colours of the
    simulator's own rendering). Each box is labelled ``"<module index> <part>"``: a
    servo is one module with two boxes (its base in its parent's link, its moving box
    in its own), so the set of module indices is the set of realised modules.
``robot/trail``
    The path of the base link's origin over the replay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qdmod.robots.builder import COLOURS
from qdmod.robots.geometry import Realisation
from qdmod.robots.terrains import Terrain

#: Colour of the terrain's boxes and ground (RGBA).
TERRAIN_COLOUR = (128, 122, 110, 255)
GROUND_COLOUR = (92, 98, 90, 255)


@dataclass(frozen=True)
class LinkBoxes:
    """The boxes of one link, in the link's frame, as ``rr.Boxes3D`` takes them.

    Attributes
    ----------
    centres, half_sizes : numpy.ndarray
        ``(n, 3)``.
    quaternions : numpy.ndarray
        ``(n, 4)`` ``(x, y, z, w)``.
    colours : numpy.ndarray
        ``(n, 4)`` uint8.
    labels : list of str
        ``"<module index> <part>"`` per box.
    """

    centres: np.ndarray
    half_sizes: np.ndarray
    quaternions: np.ndarray
    colours: np.ndarray
    labels: list[str]


def link_boxes(realisation: Realisation) -> list[LinkBoxes]:
    """One :class:`LinkBoxes` per link of ``realisation``, in link order."""
    out = []
    for link in realisation.links:
        local = link.local_boxes()
        out.append(LinkBoxes(
            centres=np.array([frame.position for frame, _, _ in local]).reshape(-1, 3),
            half_sizes=np.array([half for _, half, _ in local]).reshape(-1, 3),
            quaternions=np.array([frame.quaternion() for frame, _, _ in local]).reshape(-1, 4),
            colours=np.round(np.array([COLOURS[b.part] for b in link.boxes]) * 255)
            .astype(np.uint8).reshape(-1, 4),
            labels=[f"{b.module} {b.part}" for b in link.boxes],
        ))
    return out


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def terrain_boxes(terrain: Terrain, view: float = 2.5
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centres, half sizes, quaternions and colours of the terrain near the start.

    The ground plane becomes a slab 1 cm thick whose top is the plane; axis-aligned
    boxes are cut to the square ``|x|, |y| <= view``; turned boxes (the ripple rings)
    are kept whole when their centre lies in it.
    """
    centres = [(0.0, 0.0, terrain.plane_height - 0.005)]
    halves = [(view, view, 0.005)]
    turns = [(0.0, 0.0, 0.0, 1.0)]
    colours = [GROUND_COLOUR]
    for box in terrain.boxes():
        centre = np.array(box.center, dtype=np.float64)
        half = np.array(box.half_extents, dtype=np.float64)
        if box.yaw == 0.0:
            low = np.maximum(centre[:2] - half[:2], -view)
            high = np.minimum(centre[:2] + half[:2], view)
            if np.any(high <= low):
                continue
            centre[:2], half[:2] = (low + high) / 2, (high - low) / 2
        elif np.any(np.abs(centre[:2]) > view):
            continue
        centres.append(tuple(centre))
        halves.append(tuple(half))
        turns.append(_yaw_quaternion(box.yaw))
        colours.append(TERRAIN_COLOUR)
    return (np.array(centres), np.array(halves), np.array(turns),
            np.array(colours, dtype=np.uint8))
