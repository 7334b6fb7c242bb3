"""The Representation protocol: how a genome type is created and varied."""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from qdmod.individuals import object_array


class Representation(ABC):
    """Random / mutate / crossover on batches of genomes of one type.

    Strategies call these and never look inside a genome. Every method takes a
    ``numpy.random.Generator`` so that the caller owns all randomness.

    Attributes
    ----------
    solution_dim : int or tuple
        The shape of one genome as stored in a ``GridArchive`` (``()`` for objects).
    solution_dtype : numpy dtype or object
        The archive's solution dtype (``object`` for non-array genomes).
    """

    solution_dim: int | tuple[int, ...] = ()
    solution_dtype: Any = object
    #: Whether the lineage store keeps every genome by default (off for cheap vectors).
    store_genomes: bool = False

    def serialize(self, genome: Any) -> str:
        """One genome as text for the lineage store (default: JSON of its values)."""
        return json.dumps(np.asarray(genome).tolist())

    def deserialize(self, text: str) -> Any:
        """Inverse of :meth:`serialize`."""
        return np.asarray(json.loads(text), dtype=self.solution_dtype)

    def structure_changed(self, parent: Any, child: Any) -> bool | None:
        """Whether ``child``'s body differs from ``parent``'s (for lineage figures).

        None (the default) means the representation has no notion of a body apart from
        its parameters; analysis then falls back on a change of descriptor cell.
        """
        return None

    @abstractmethod
    def random(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` new genomes for the initial population, shape ``(n, ...)``."""

    @abstractmethod
    def mutate(self, genomes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Mutated copies of ``genomes`` (the inputs are never modified)."""

    @abstractmethod
    def crossover(
        self, first: np.ndarray, second: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """One child per pair ``(first[i], second[i])``."""

    def config(self) -> dict[str, Any]:
        """The representation's parameters, as JSON-serialisable values."""
        return {"name": type(self).__name__}


class ObjectRepresentation(Representation):
    """Base for genome types that are Python objects (trees, graphs, dicts ...).

    Subclasses implement the per-genome methods; batches are built element-wise into
    object arrays of shape ``(n,)``.
    """

    solution_dim: tuple[int, ...] = ()
    solution_dtype: Any = object

    @abstractmethod
    def random_one(self, rng: np.random.Generator) -> Any:
        """One new genome."""

    @abstractmethod
    def mutate_one(self, genome: Any, rng: np.random.Generator) -> Any:
        """A mutated copy of ``genome``."""

    @abstractmethod
    def crossover_one(self, first: Any, second: Any, rng: np.random.Generator) -> Any:
        """One child of ``first`` and ``second``."""

    def random(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` new genomes as an object array."""
        return object_array([self.random_one(rng) for _ in range(n)])

    def mutate(self, genomes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Mutated copies, as an object array."""
        return object_array([self.mutate_one(g, rng) for g in genomes])

    def crossover(
        self, first: np.ndarray, second: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """One child per pair, as an object array."""
        return object_array(
            [self.crossover_one(a, b, rng) for a, b in zip(first, second, strict=True)]
        )
