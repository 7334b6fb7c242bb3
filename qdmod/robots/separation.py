"""Signed separation of oriented boxes, for many pairs at once (separating-axis theorem).

For two boxes, each of the 15 candidate axes (the 3 face normals of each box and the 9
cross products of their edges, normalised) gives the gap between their projections:
``|d . L| - r_a(L) - r_b(L)``. The largest of these gaps is the box pair's *separation*:

* positive: the boxes are apart, and by at least that much (the distance between them
  is at least the separation; it is exact when a face normal separates them, as for
  boxes side by side);
* negative: they interpenetrate, and ``-separation`` is the penetration depth, the
  shortest translation that pulls them apart (exact for convex polytopes).

This is what the realisation's overlap test, the collision-pair pruning of
:mod:`qdmod.robots.collision` and the interpenetration audit of
:mod:`qdmod.robots.audit` measure.
"""

from __future__ import annotations

import math

import numpy as np

from qdmod.robots.small_linalg import matmul3, matvec3, rmatvec3

_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def separation(ca: np.ndarray, ra: np.ndarray, ha: np.ndarray,
               cb: np.ndarray, rb: np.ndarray, hb: np.ndarray) -> np.ndarray:
    """Signed separation (m) of box pairs, broadcasting over leading dimensions.

    Parameters
    ----------
    ca, cb : numpy.ndarray
        ``(..., 3)`` box centres.
    ra, rb : numpy.ndarray
        ``(..., 3, 3)`` rotations; the columns are the box axes.
    ha, hb : numpy.ndarray
        ``(..., 3)`` half extents along the box axes.

    Returns
    -------
    numpy.ndarray
        ``(...)``: positive gap or negative penetration depth, see the module docstring.
    """
    ca, cb, ha, hb = (np.asarray(x, dtype=np.float64) for x in (ca, cb, ha, hb))
    ra, rb = np.asarray(ra, dtype=np.float64), np.asarray(rb, dtype=np.float64)
    # Everything in A's frame: r[i, j] = A_i . B_j, t = A^T (cb - ca).
    r = matmul3(np.swapaxes(ra, -1, -2), rb)                           # (..., 3, 3)
    t = rmatvec3(ra, cb - ca)                                          # (..., 3)
    ar = np.abs(r) + 1e-12                      # guards the cross axes of parallel edges
    gap_a = np.abs(t) - ha - matvec3(ar, hb)                           # A's normals
    tb = rmatvec3(r, t)
    gap_b = np.abs(tb) - hb - rmatvec3(ar, ha)                         # B's normals
    # Edge cross products A_i x B_j, of length sin(angle(A_i, B_j)).
    rad_a = (ha[..., _NEXT, None] * ar[..., _PREV, :] + ha[..., _PREV, None] * ar[..., _NEXT, :])
    rad_b = (hb[..., None, _NEXT] * ar[..., :, _PREV] + hb[..., None, _PREV] * ar[..., :, _NEXT])
    dist = np.abs(t[..., _PREV, None] * r[..., _NEXT, :] - t[..., _NEXT, None] * r[..., _PREV, :])
    length = np.sqrt(np.clip(1.0 - r * r, 0.0, None))
    valid = length > 1e-6                       # parallel edges: covered by the normals
    gap_x = np.where(valid, (dist - rad_a - rad_b) / np.where(valid, length, 1.0), -np.inf)
    gap: np.ndarray = np.maximum(np.maximum(gap_a.max(-1), gap_b.max(-1)), gap_x.max((-1, -2)))
    return gap


def rotation_z(angles: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotations by ``angles`` ``(...)`` (rad) about +Z.

    The cosines and sines come from :func:`math.cos` and :func:`math.sin` (the C
    library's), once per distinct angle, not from NumPy's ufuncs, whose kernels NumPy
    picks per CPU.
    """
    angles = np.asarray(angles, dtype=np.float64)
    distinct, where = np.unique(angles, return_inverse=True)
    c = np.array([math.cos(a) for a in distinct.tolist()])[where].reshape(angles.shape)
    s = np.array([math.sin(a) for a in distinct.tolist()])[where].reshape(angles.shape)
    out = np.zeros((*angles.shape, 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out
