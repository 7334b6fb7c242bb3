"""Ready-made representations of common genome types."""

from qdmod.representations.gaussian_vector import GaussianVector

__all__ = ["GaussianVector"]
