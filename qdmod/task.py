"""The Task protocol: what a benchmark gives the Optimizer."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from qdmod.descriptor_space import DescriptorSpace
from qdmod.representation import Representation


@dataclass(frozen=True, eq=False)
class Evaluations:
    """What a task returns for a batch of genomes.

    Attributes
    ----------
    fitness : numpy.ndarray
        ``(n,)`` float64, higher is better.
    descriptors : numpy.ndarray
        ``(n, d)`` float64.
    status : numpy.ndarray, optional
        ``(n,)`` str; None means every evaluation is "ok" (the evaluation layer still
        marks non-finite values as failed).
    errors : numpy.ndarray, optional
        ``(n,)`` object, an error text per row or None.
    """

    fitness: np.ndarray
    descriptors: np.ndarray
    status: np.ndarray | None = None
    errors: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.fitness)


class Task(ABC):
    """A problem to illuminate: a genome space, a descriptor space and an evaluation.

    A task must be picklable and cheap to pickle: worker processes receive it once and
    build any expensive state (a simulator, a terrain) lazily, on first use, then keep
    it across evaluations.

    Subclasses set :attr:`name`, :attr:`representation` and :attr:`descriptor_space`,
    and implement either :meth:`evaluate` (a whole batch, vectorised) or
    :meth:`evaluate_one` (one genome; the default :meth:`evaluate` loops over it).
    """

    #: Short name used in configurations and on the command line.
    name: str = "task"
    #: Random / mutate / crossover for this task's genome type.
    representation: Representation
    #: Descriptor bounds and grid.
    descriptor_space: DescriptorSpace

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Evaluates a batch of genomes, in order.

        Parameters
        ----------
        genomes : numpy.ndarray
            ``(n, ...)`` genomes of this task's representation.
        """
        results = [self.evaluate_one(g) for g in genomes]
        fitness = np.array([r[0] for r in results], dtype=np.float64)
        descriptors = np.array([r[1] for r in results], dtype=np.float64).reshape(
            len(results), self.descriptor_space.dim
        )
        return Evaluations(fitness, descriptors)

    def evaluate_one(self, genome: Any) -> tuple[float, np.ndarray]:
        """Evaluates one genome into ``(fitness, descriptors)``."""
        raise NotImplementedError(
            f"{type(self).__name__} must implement evaluate() or evaluate_one()"
        )

    def config(self) -> dict[str, Any]:
        """The task's parameters, as JSON-serialisable values (saved with every run)."""
        return {"name": self.name}

    @abstractmethod
    def __repr__(self) -> str: ...
