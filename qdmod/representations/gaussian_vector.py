"""Real-vector genomes with Gaussian mutation, as pyribs' GaussianEmitter varies them."""

from __future__ import annotations

from typing import Any

import numpy as np

from qdmod.checks import check_int, check_non_negative
from qdmod.representation import Representation


class GaussianVector(Representation):
    """Real vectors of fixed length; Gaussian initialisation and mutation.

    Initial genomes are ``x0 + N(0, sigma^2)`` and mutation adds ``N(0, sigma^2)``
    noise, exactly as ``ribs.emitters.GaussianEmitter`` does (empty archive and
    non-empty archive respectively). Crossover is uniform: each gene comes from either
    parent with probability one half. Optional bounds clip every output.

    Parameters
    ----------
    dim : int
        Genome length.
    sigma : float
        Standard deviation of the noise.
    x0 : float or array-like
        Centre of the initial distribution.
    lower, upper : float or array-like, optional
        Clip bounds; None means unbounded.
    """

    solution_dtype: Any = np.float64

    def __init__(
        self,
        dim: int,
        sigma: float = 0.5,
        x0: float | np.ndarray = 0.0,
        lower: float | np.ndarray | None = None,
        upper: float | np.ndarray | None = None,
    ) -> None:
        self.dim = check_int("dim", dim, 1)
        self.sigma = check_non_negative("sigma", sigma)
        self.x0 = np.broadcast_to(np.asarray(x0, dtype=np.float64), (self.dim,)).copy()
        self.lower = None if lower is None else np.broadcast_to(lower, (self.dim,)).copy()
        self.upper = None if upper is None else np.broadcast_to(upper, (self.dim,)).copy()

    # read-only, derived from dim, over the base class's plain attribute
    @property
    def solution_dim(self) -> int:  # type: ignore[override]
        """Genome length, as the archive's ``solution_dim``."""
        return self.dim

    def _clip(self, genomes: np.ndarray) -> np.ndarray:
        if self.lower is None and self.upper is None:
            return genomes
        clipped: np.ndarray = np.clip(genomes, self.lower, self.upper)
        return clipped

    def random(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(n, dim)`` genomes ``x0 + N(0, sigma^2)``."""
        return self._clip(self.x0 + rng.normal(scale=self.sigma, size=(n, self.dim)))

    def mutate(self, genomes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``genomes + N(0, sigma^2)``, shape ``(n, dim)``."""
        genomes = np.asarray(genomes, dtype=np.float64)
        return self._clip(genomes + rng.normal(scale=self.sigma, size=genomes.shape))

    def crossover(
        self, first: np.ndarray, second: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Uniform crossover, one child per row."""
        first = np.asarray(first, dtype=np.float64)
        second = np.asarray(second, dtype=np.float64)
        take_first = rng.random(first.shape) < 0.5
        return np.where(take_first, first, second)

    def config(self) -> dict[str, Any]:
        """Parameters of this representation."""
        return {"name": "gaussian-vector", "dim": self.dim, "sigma": self.sigma}
