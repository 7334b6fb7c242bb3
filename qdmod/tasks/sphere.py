"""The sphere linear projection benchmark (Fontaine et al. 2020), as in pyribs' example."""

from __future__ import annotations

from typing import Any

import numpy as np

from qdmod.checks import check_int, check_non_negative
from qdmod.descriptor_space import DescriptorSpace
from qdmod.representations.gaussian_vector import GaussianVector
from qdmod.task import Evaluations, Task

#: Half-width of the sphere's usual search box.
BOUND = 5.12
#: Where the optimum is moved to on every coordinate.
SHIFT = 0.4 * BOUND


def sphere(solutions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Objectives and measures of a batch of real vectors.

    The optimum is moved to ``0.4 * 5.12`` on every coordinate and the objective is
    normalised to ``[0, 100]`` over the box ``[-5.12, 5.12]^dim`` (100 at the optimum;
    solutions far outside the box can score below 0). For the measures, each value
    outside ``[-5.12, 5.12]`` is replaced by ``5.12`` divided by it; the two measures are
    the sums of the first and of the second half of the coordinates.

    Parameters
    ----------
    solutions : numpy.ndarray
        ``(n, dim)`` real vectors.

    Returns
    -------
    objectives : numpy.ndarray
        ``(n,)``.
    measures : numpy.ndarray
        ``(n, 2)``.
    """
    solutions = np.asarray(solutions, dtype=np.float64)
    dim = solutions.shape[1]
    worst = (-BOUND - SHIFT) ** 2 * dim
    raw = np.sum(np.square(solutions - SHIFT), axis=1)
    objectives = (raw - worst) / (0.0 - worst) * 100.0
    clipped = solutions.copy()
    outside = (clipped < -BOUND) | (clipped > BOUND)
    clipped[outside] = BOUND / clipped[outside]
    half = dim // 2
    measures = np.stack(
        [clipped[:, :half].sum(axis=1), clipped[:, half:].sum(axis=1)], axis=1
    )
    return objectives, measures


class Sphere(Task):
    """The sphere linear projection task on real vectors of length ``dim``.

    Descriptor grid: ``resolution x resolution`` cells over
    ``[-dim/2 * 5.12, dim/2 * 5.12]`` on both measures (100 x 100 by default, as in
    pyribs' sphere example). QD-score offset 0, as there.

    Parameters
    ----------
    dim : int
        Genome length (at least 2).
    resolution : int
        Cells along each measure.
    sigma : float
        Standard deviation of the default Gaussian representation.

    Raises
    ------
    TypeError
        If ``dim`` or ``resolution`` is not an integer, or ``sigma`` not a number.
    ValueError
        If one is out of range (NaN, negative ...).
    """

    name = "sphere"

    def __init__(self, dim: int = 100, resolution: int = 100, sigma: float = 0.5) -> None:
        self.dim = check_int("dim", dim, 2)
        self.resolution = check_int("resolution", resolution, 1)
        self.sigma = check_non_negative("sigma", sigma)
        self.representation = GaussianVector(self.dim, sigma=self.sigma, x0=0.0)
        bound = self.dim / 2 * BOUND
        self.descriptor_space = DescriptorSpace.uniform(
            ("measure_0", "measure_1"), -bound, bound, self.resolution, qd_offset=0.0
        )

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Vectorised evaluation of ``(n, dim)`` genomes."""
        genomes = np.asarray(genomes, dtype=np.float64)
        if genomes.ndim != 2 or genomes.shape[1] != self.dim:
            raise ValueError(f"expected genomes of shape (n, {self.dim}), got {genomes.shape}")
        objectives, measures = sphere(genomes)
        return Evaluations(objectives, measures)

    def config(self) -> dict[str, Any]:
        """Parameters of this task."""
        return {"name": self.name, "dim": self.dim, "resolution": self.resolution,
                "sigma": self.sigma}

    def __repr__(self) -> str:
        """The task as ``Sphere(dim=..., resolution=..., sigma=...)``."""
        return f"Sphere(dim={self.dim}, resolution={self.resolution}, sigma={self.sigma})"
