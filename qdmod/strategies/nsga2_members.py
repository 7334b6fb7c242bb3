"""What NSGA-II's pymoo individuals carry, and the genome batches they are varied in.

pymoo runs on opaque genomes: the problem has a single variable of ``dtype=object``
that holds, per pymoo individual, a :class:`Member`, the record of what qdmod knows
about it (its genome, the qdmod id it was given, the ids of its parents, its
evaluation). :class:`Variation` is the task's representation with the strategy's
generator, and stacks genomes into the batches the representation expects.
Used by the pymoo adapter (:mod:`qdmod.strategies.nsga2_pymoo`), the checkpoint
encoding (:mod:`qdmod.strategies.nsga2_state`) and :class:`~qdmod.strategies.NSGA2`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from qdmod.individuals import object_array
from qdmod.representation import Representation

if TYPE_CHECKING:
    from pymoo.core.individual import Individual

__all__ = ["Member", "Variation", "as_variables", "member_of", "told_id"]


@dataclass(eq=False, slots=True)
class Member:
    """What qdmod knows about one pymoo individual; stored as its only variable."""

    genome: Any
    parents: tuple[int, int]
    operator: str
    id: int | None = None
    fitness: float = np.nan
    descriptors: np.ndarray | None = None
    ok: bool = False
    #: Its diversity as first computed, kept only under the ``stale_diversity`` ablation.
    diversity: np.ndarray | None = None


def member_of(individual: Individual) -> Member:
    """The :class:`Member` a pymoo individual carries as its only variable."""
    return cast(Member, individual.X[0])


def told_id(member: Member) -> int:
    """The qdmod id of ``member``, which ``tell()`` has given it."""
    # pymoo mates and keeps only members that tell() has given their ids
    assert member.id is not None
    return member.id


def as_variables(members: list[Member]) -> np.ndarray:
    """The ``(n, 1)`` object array pymoo stores as X."""
    return object_array(members).reshape(-1, 1)


class Variation:
    """The task's representation, the strategy's generator and genome batching."""

    def __init__(self, representation: Representation, rng: np.random.Generator) -> None:
        self.representation = representation
        self.rng = rng
        self.object_genomes = np.dtype(representation.solution_dtype) == np.dtype(object)

    def stack(self, genomes: list[Any]) -> np.ndarray:
        """Genomes as the ``(n, ...)`` batch the representation expects."""
        if self.object_genomes:
            return object_array(genomes)
        return np.stack(genomes)

    def empty(self) -> np.ndarray:
        """A batch of zero genomes."""
        dim = self.representation.solution_dim
        shape = (0, *((dim,) if isinstance(dim, int) else dim))
        return np.empty(shape, dtype=self.representation.solution_dtype)
