"""3 x 3 linear algebra written out elementwise, the same to the bit on every CPU.

NumPy's ``@``, ``np.dot``, ``np.linalg`` and ``np.einsum`` go through OpenBLAS/LAPACK
or NumPy's own SIMD kernels, which are chosen per CPU at run time; they order and fuse
their multiply-adds differently (FMA or not, several partial sums or one), so the same
product can differ in its last bits from one CPU to the next. A robot's geometry and
mass properties then differ, and chaotic robots diverge (a seeded evaluation gave
other fitnesses under OpenBLAS's Katmai kernels than under its Haswell ones).

Here every product is a fixed sequence of elementwise ``*`` and ``+`` (NumPy ufuncs or
Python floats, each one correctly rounded, none fused), so the result depends only on
the inputs. The functions broadcast over leading dimensions where noted.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

#: Most sweeps of :func:`eigh3`; a 3 x 3 matrix converges in well under ten.
MAX_SWEEPS = 50
#: The rotation order of one cyclic Jacobi sweep.
_PAIRS = ((0, 1), (0, 2), (1, 2))


def matmul3(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """The matrix product ``a @ b`` of ``(..., 3, 3)`` matrices, broadcasting.

    Parameters
    ----------
    a, b : array_like
        ``(..., 3, 3)``.

    Returns
    -------
    numpy.ndarray
        ``(..., 3, 3)``: ``out[..., i, j] = a[..., i, 0] b[..., 0, j] + a[..., i, 1]
        b[..., 1, j] + a[..., i, 2] b[..., 2, j]``, summed left to right.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    out: np.ndarray = (a[..., :, 0:1] * b[..., 0:1, :] + a[..., :, 1:2] * b[..., 1:2, :]
                       + a[..., :, 2:3] * b[..., 2:3, :])
    return out


def matvec3(a: ArrayLike, v: ArrayLike) -> np.ndarray:
    """The product ``a @ v`` of ``(..., 3, 3)`` matrices and ``(..., 3)`` vectors.

    Parameters
    ----------
    a : array_like
        ``(..., 3, 3)``.
    v : array_like
        ``(..., 3)``.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)``: ``out[..., i] = a[..., i, 0] v[..., 0] + a[..., i, 1] v[..., 1]
        + a[..., i, 2] v[..., 2]``, summed left to right.
    """
    a, v = np.asarray(a, dtype=np.float64), np.asarray(v, dtype=np.float64)
    out: np.ndarray = (a[..., :, 0] * v[..., 0:1] + a[..., :, 1] * v[..., 1:2]
                       + a[..., :, 2] * v[..., 2:3])
    return out


def rmatvec3(a: ArrayLike, v: ArrayLike) -> np.ndarray:
    """The product ``a.T @ v`` (``v @ a``) of ``(..., 3, 3)`` matrices and ``(..., 3)`` vectors.

    Parameters
    ----------
    a : array_like
        ``(..., 3, 3)``.
    v : array_like
        ``(..., 3)``.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)``: ``out[..., j] = a[..., 0, j] v[..., 0] + a[..., 1, j] v[..., 1]
        + a[..., 2, j] v[..., 2]``, summed left to right.
    """
    return matvec3(np.swapaxes(np.asarray(a, dtype=np.float64), -1, -2), v)


def dot3(u: ArrayLike, v: ArrayLike) -> np.ndarray:
    """The dot products of ``(..., 3)`` vectors, ``u0 v0 + u1 v1 + u2 v2`` left to right.

    Parameters
    ----------
    u, v : array_like
        ``(..., 3)``.

    Returns
    -------
    numpy.ndarray
        ``(...)``; a 0-d array for two single vectors.
    """
    u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    out: np.ndarray = u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]
    return out


def det3(a: ArrayLike) -> float:
    """The determinant of a ``(3, 3)`` matrix, by cofactors along the first row.

    Parameters
    ----------
    a : array_like
        ``(3, 3)``.

    Returns
    -------
    float
    """
    m: list[list[float]] = np.asarray(a, dtype=np.float64).tolist()
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


def _rotate(a: list[list[float]], v: list[list[float]], p: int, q: int) -> bool:
    """One Jacobi rotation zeroing ``a[p][q]`` (in place); False if it is negligible.

    ``a`` is symmetric and both its triangles are kept; ``v`` accumulates the rotations
    in its columns.
    """
    apq = a[p][q]
    app, aqq = a[p][p], a[q][q]
    g = 100.0 * abs(apq)
    if abs(app) + g == abs(app) and abs(aqq) + g == abs(aqq):
        a[p][q] = a[q][p] = 0.0               # below the diagonal's last bit
        return apq != 0.0
    theta = (aqq - app) / (2.0 * apq)
    t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
    if theta < 0.0:
        t = -t
    c = 1.0 / math.sqrt(t * t + 1.0)
    s = t * c
    r = 3 - p - q                             # the third index (0 + 1 + 2 = 3)
    arp, arq = a[r][p], a[r][q]
    a[r][p] = a[p][r] = c * arp - s * arq
    a[r][q] = a[q][r] = s * arp + c * arq
    a[p][p] = app - t * apq
    a[q][q] = aqq + t * apq
    a[p][q] = a[q][p] = 0.0
    for row in v:
        vp, vq = row[p], row[q]
        row[p] = c * vp - s * vq
        row[q] = s * vp + c * vq
    return True


def eigh3(a: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and eigenvectors of a symmetric ``(3, 3)`` matrix (cyclic Jacobi).

    Sweeps of Jacobi rotations, in the fixed order (0, 1), (0, 2), (1, 2), until a
    sweep has nothing left to rotate (off-diagonal entries below the last bit of the
    diagonal's). Only Python float arithmetic and ``math.sqrt`` (both correctly
    rounded) are used, so the result is the same on every CPU. Each eigenvector is
    signed so that its component of largest magnitude (the first such) is positive,
    except the third, which is then flipped if needed to make the matrix a rotation.

    Parameters
    ----------
    a : array_like
        ``(3, 3)`` symmetric matrix; only its upper triangle is read.

    Returns
    -------
    values : numpy.ndarray
        ``(3,)`` eigenvalues, ascending.
    vectors : numpy.ndarray
        ``(3, 3)`` right-handed orthonormal eigenvectors in the columns (determinant
        +1), ``vectors[:, k]`` for ``values[k]``.

    Raises
    ------
    ValueError
        If ``a`` is not ``(3, 3)`` or not finite.
    """
    m = np.asarray(a, dtype=np.float64)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        raise ValueError(f"need a finite (3, 3) matrix, got shape {m.shape}")
    upper = m.tolist()
    work = [[upper[min(i, j)][max(i, j)] for j in range(3)] for i in range(3)]
    vectors = [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]
    for _ in range(MAX_SWEEPS):
        rotated = [_rotate(work, vectors, p, q) for p, q in _PAIRS]
        if not any(rotated):
            break
    order = sorted(range(3), key=lambda k: (work[k][k], k))
    values = np.array([work[k][k] for k in order])
    columns = [_signed([vectors[i][k] for i in range(3)]) for k in order]
    out = np.array(columns).T
    if det3(out) < 0.0:
        out[:, 2] = -out[:, 2]
    return values, out


def _signed(column: list[float]) -> list[float]:
    """``column`` or its negation, whichever has its largest-magnitude entry positive."""
    big = max(range(3), key=lambda i: (abs(column[i]), -i))
    return [-x for x in column] if column[big] < 0.0 else column
