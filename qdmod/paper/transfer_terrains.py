"""The transfer runs' terrains, sized so that the robots reach their features.

A transfer run continues a flat-ground population on the wall or the ripple terrain.
It measures nothing unless the robots meet the terrain's feature within the simulated
time: at 1 s a robot walks a few centimetres and never reaches the default ripple's
first ring at 0.6 m, so its fitness there is its flat one to the last digit. Each scale
therefore places the first feature at :attr:`~qdmod.paper.scales.Scale.feature_distance`
from the start, within what its robots walk: every horizontal distance of the default
terrain (:mod:`qdmod.robots.terrains`) is multiplied by one factor, and the heights,
which are about the modules' size, are kept. The first feature is where the wall
terrain's platform ends (its edge, then the ditch) and where the ripple's first ring
begins.
"""

from __future__ import annotations

from typing import Any

#: The horizontal dimensions of each terrain kind, scaled together.
HORIZONTAL: dict[str, tuple[str, ...]] = {
    "wall": ("platform_half_size", "ditch_width", "wall_distance", "wall_thickness"),
    "ripple": ("first_radius", "spacing", "segment_length"),
}


def _default(kind: str, name: str) -> float:
    from qdmod.robots.terrains import TERRAINS  # imports pybullet: only when sizing

    return float(getattr(TERRAINS[kind](), name))


def first_feature(kind: str, params: dict[str, Any] | None = None) -> float:
    """Distance (m) from the start to the first feature of the terrain ``kind``.

    The wall terrain's platform edge; the inner side of the ripple's first ring.
    ``params`` override the defaults, as in :func:`~qdmod.robots.terrains.make_terrain`.
    """
    params = params or {}
    if kind == "wall":
        return float(params.get("platform_half_size", _default(kind, "platform_half_size")))
    if kind == "ripple":
        radius = params.get("first_radius", _default(kind, "first_radius"))
        thickness = params.get("thickness", _default(kind, "thickness"))
        return float(radius - thickness / 2)
    raise ValueError(f"terrain {kind!r} has no feature to transfer to "
                     f"(valid: {', '.join(HORIZONTAL)})")


def transfer_terrain_params(kind: str, feature_distance: float) -> dict[str, float]:
    """Dimensions of the terrain ``kind`` with its first feature ``feature_distance`` away.

    Every horizontal dimension (:data:`HORIZONTAL`) of the default terrain is scaled by
    ``feature_distance / first_feature(kind)``; heights and the ripple's ring thickness
    are kept.

    Raises
    ------
    ValueError
        ``kind`` has no feature, or ``feature_distance`` is not positive or leaves the
        scaled terrain inconsistent (the terrain's own check names it).
    """
    if not feature_distance > 0:
        raise ValueError(f"feature_distance must be positive, got {feature_distance!r}")
    factor = feature_distance / first_feature(kind)
    if kind == "ripple":  # the ring's inner side, not its centre line, is placed
        thickness = _default(kind, "thickness")
        factor = (feature_distance + thickness / 2) / _default(kind, "first_radius")
    params = {name: round(_default(kind, name) * factor, 6) for name in HORIZONTAL[kind]}
    from qdmod.robots.terrains import make_terrain

    make_terrain(kind, **params)  # consistent, or the terrain's own error
    return params


__all__ = ["HORIZONTAL", "first_feature", "transfer_terrain_params"]
