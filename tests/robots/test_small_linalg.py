"""The elementwise 3 x 3 linear algebra agrees with NumPy's, and is made of fixed steps."""

from __future__ import annotations

import numpy as np
import pytest

from qdmod.robots.geometry import Frame, mass_properties
from qdmod.robots.small_linalg import det3, dot3, eigh3, matmul3, matvec3, rmatvec3


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261224)


def test_products_agree_with_numpy(rng) -> None:
    a, b = rng.normal(size=(4, 5, 3, 3)), rng.normal(size=(5, 3, 3))
    v = rng.normal(size=(4, 5, 3))
    assert np.allclose(matmul3(a, b), a @ b, rtol=0, atol=1e-14)
    assert np.allclose(matvec3(a, v), np.einsum("...ij,...j->...i", a, v), rtol=0, atol=1e-14)
    assert np.allclose(rmatvec3(a, v), np.einsum("...ij,...i->...j", a, v), rtol=0, atol=1e-14)
    assert np.allclose(dot3(v, v), (v * v).sum(-1), rtol=0, atol=1e-14)
    assert det3(a[0, 0]) == pytest.approx(np.linalg.det(a[0, 0]), abs=1e-14)


def test_products_sum_left_to_right() -> None:
    # (1 + 2**-53) + 2**-53 rounds twice to 1; a sum in another order would not.
    row = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    v = np.array([1.0, 2.0**-53, 2.0**-53])
    assert matvec3(row, v)[0] == 1.0
    assert dot3(row[0], v) == 1.0


def _symmetric(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(3, 3))
    return a + a.T


@pytest.mark.parametrize("kind", ["random", "diagonal", "double", "triple"])
def test_eigh3_is_an_eigendecomposition(rng, kind: str) -> None:
    for _ in range(200):
        a = _symmetric(rng)
        if kind == "diagonal":
            a = np.diag(rng.normal(size=3))
        elif kind == "double":                       # a repeated eigenvalue
            q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
            a = q @ np.diag([1.0, 1.0, 3.0]) @ q.T
        elif kind == "triple":
            a = 2.5 * np.eye(3)
        values, vectors = eigh3(a)
        assert np.all(np.diff(values) >= 0)
        assert np.allclose(values, np.linalg.eigvalsh(a), rtol=0, atol=1e-13)
        assert np.allclose(vectors.T @ vectors, np.eye(3), rtol=0, atol=1e-14)
        assert det3(vectors) == pytest.approx(1.0, abs=1e-14)
        assert np.allclose(vectors @ np.diag(values) @ vectors.T, a, rtol=0, atol=1e-13)


def test_eigh3_of_a_robot_inertia_matches_lapack() -> None:
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    boxes = [(Frame(np.eye(3), np.array([0.0, 0.0, 0.03])), np.array([0.03, 0.03, 0.03]), 0.1),
             (Frame(turn, np.array([0.06, 0.02, 0.03])), np.array([0.03, 0.028, 0.028]), 0.08)]
    _, _, tensor = mass_properties(boxes)
    values, vectors = eigh3(tensor)
    want_values, want_vectors = np.linalg.eigh(tensor)
    assert np.allclose(values, want_values, rtol=1e-14, atol=0)
    # The same axes, up to sign (the moments are distinct).
    assert np.allclose(np.abs(vectors.T @ want_vectors), np.eye(3), rtol=0, atol=1e-12)


def test_eigh3_rejects_what_it_cannot_decompose() -> None:
    with pytest.raises(ValueError, match="finite"):
        eigh3(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        eigh3(np.eye(2))
