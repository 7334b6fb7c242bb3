"""Projection of a population into the task's grid, for population-based strategies."""

from __future__ import annotations

from typing import TYPE_CHECKING

from qdmod.descriptor_space import DescriptorSpace, archive_fields
from qdmod.individuals import Individuals
from qdmod.representation import Representation

if TYPE_CHECKING:  # pyribs is imported when an archive is made, not with qdmod
    from ribs.archives import GridArchive


def project_population(
    population: Individuals, space: DescriptorSpace, representation: Representation
) -> GridArchive:
    """A ``GridArchive`` holding the best individual of ``population`` in each cell.

    Failed individuals are left out. The archive stores ids, parents, births and
    operators like every qdmod archive.
    """
    archive = space.make_archive(representation.solution_dim, representation.solution_dtype)
    ok = population.take(population.ok)
    if len(ok):
        assert ok.fitness is not None and ok.descriptors is not None  # an evaluated batch
        archive.add(ok.genomes, ok.fitness, ok.descriptors, **archive_fields(ok))
    return archive
