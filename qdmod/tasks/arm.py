"""The planar arm repertoire: reach every point with the smoothest joint angles."""

from __future__ import annotations

from typing import Any

import numpy as np

from qdmod.checks import check_int, check_non_negative
from qdmod.descriptor_space import DescriptorSpace
from qdmod.representations.gaussian_vector import GaussianVector
from qdmod.task import Evaluations, Task


def arm(angles: np.ndarray, link_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Objectives and end-effector positions of a batch of planar arms.

    Joint ``i`` turns link ``i`` by ``angles[:, i]`` relative to link ``i - 1``.

    Parameters
    ----------
    angles : numpy.ndarray
        ``(n, dof)`` joint angles in radians.
    link_lengths : numpy.ndarray
        ``(dof,)`` link lengths.

    Returns
    -------
    objectives : numpy.ndarray
        ``(n,)`` negative variance of the joint angles (0 is best: all angles equal).
    positions : numpy.ndarray
        ``(n, 2)`` end-effector ``(x, y)``.
    """
    angles = np.asarray(angles, dtype=np.float64)
    objectives = -np.var(angles, axis=1)
    cumulative = np.cumsum(angles, axis=1)
    x = np.sum(link_lengths * np.cos(cumulative), axis=1)
    y = np.sum(link_lengths * np.sin(cumulative), axis=1)
    return objectives, np.stack([x, y], axis=1)


class Arm(Task):
    """A planar arm of ``dof`` unit links; descriptors are the end-effector position.

    Genomes are joint angles in ``[-pi, pi]`` (Gaussian mutation, clipped). The grid
    covers ``[-dof, dof]^2`` with ``resolution x resolution`` cells. Objective: negative
    variance of the joint angles, in ``[-pi^2, 0]``, hence a QD-score offset of
    ``-pi^2``.

    Parameters
    ----------
    dof : int
        Number of joints (and links).
    resolution : int
        Cells along each axis of the grid.
    sigma : float
        Mutation standard deviation in radians.

    Raises
    ------
    TypeError
        If ``dof`` or ``resolution`` is not an integer, or ``sigma`` not a number.
    ValueError
        If one is out of range (NaN, negative ...).
    """

    name = "arm"

    def __init__(self, dof: int = 20, resolution: int = 50, sigma: float = 0.1) -> None:
        self.dof = check_int("dof", dof, 1)
        self.resolution = check_int("resolution", resolution, 1)
        self.sigma = check_non_negative("sigma", sigma)
        self.link_lengths = np.ones(self.dof)
        self.representation = GaussianVector(
            self.dof, sigma=self.sigma, x0=0.0, lower=-np.pi, upper=np.pi
        )
        reach = float(self.link_lengths.sum())
        self.descriptor_space = DescriptorSpace.uniform(
            ("x", "y"), -reach, reach, self.resolution, qd_offset=-(np.pi**2)
        )

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Vectorised evaluation of ``(n, dof)`` joint angles."""
        genomes = np.asarray(genomes, dtype=np.float64)
        if genomes.ndim != 2 or genomes.shape[1] != self.dof:
            raise ValueError(f"expected genomes of shape (n, {self.dof}), got {genomes.shape}")
        objectives, positions = arm(genomes, self.link_lengths)
        return Evaluations(objectives, positions)

    def config(self) -> dict[str, Any]:
        """Parameters of this task."""
        return {"name": self.name, "dof": self.dof, "resolution": self.resolution,
                "sigma": self.sigma}

    def __repr__(self) -> str:
        """The task as ``Arm(dof=..., resolution=..., sigma=...)``."""
        return f"Arm(dof={self.dof}, resolution={self.resolution}, sigma={self.sigma})"
