"""The one-field reads of archive_reads against the pyribs reads they replace."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from ribs.archives import GridArchive

import qdmod
from qdmod.individuals import NO_PARENT
from qdmod.strategies.archive_reads import cell_values, field_at, sample_cells


def filled(solution_dtype: object = np.float64, seed: int = 0) -> GridArchive:
    """A partly filled archive of the robot task or the sphere, with qdmod's fields."""
    task = (qdmod.tasks.make("surrogate-locomotion") if solution_dtype is object
            else qdmod.tasks.make("sphere", dim=4))
    rep = task.representation
    archive = task.descriptor_space.make_archive(rep.solution_dim, rep.solution_dtype, seed=seed)
    rng = np.random.default_rng(seed)
    for k in range(3):
        genomes = rep.random(40, rng)
        evaluated = task.evaluate(genomes)
        archive.add(genomes, evaluated.fitness, evaluated.descriptors,
                    id=np.arange(40 * k, 40 * k + 40), parents=rng.integers(-1, 9, (40, 2)),
                    birth=np.full(40, 40 * k))
    assert 0 < len(archive) < archive.cells  # some cells empty, some not
    return archive


@pytest.mark.parametrize("solution_dtype", [np.float64, object])
def test_cell_values_are_the_elites_field_by_cell_and_empty_elsewhere(solution_dtype) -> None:
    archive = filled(solution_dtype)
    index, ids = archive.data(["index", "id"], return_type="tuple")
    expected = np.full(archive.cells, NO_PARENT, dtype=np.int64)
    expected[index] = ids
    values = cell_values(archive, "id", NO_PARENT)
    assert values.dtype == np.int64
    np.testing.assert_array_equal(values, expected)
    objective = cell_values(archive, "objective", np.nan)
    np.testing.assert_array_equal(objective[index], archive.data("objective"))
    assert np.isnan(np.delete(objective, index)).all()


@pytest.mark.parametrize("solution_dtype", [np.float64, object])
def test_sample_cells_draws_what_sample_elites_draws_and_leaves_the_same_generator(
        solution_dtype) -> None:
    archive = filled(solution_dtype, seed=4)
    twin = copy.deepcopy(archive)
    for n in (1, 7, 300):
        cells = sample_cells(archive, n)
        elites = twin.sample_elites(n)
        np.testing.assert_array_equal(cells, elites["index"])
        data = archive.data()  # the elites' fields, in the order of data["index"]
        order = np.argsort(data["index"])
        rows = order[np.searchsorted(data["index"], cells, sorter=order)]
        for field in ("solution", "id", "parents"):
            got, want = field_at(archive, field, cells), data[field][rows]
            assert got.shape == want.shape == elites[field].shape
            if solution_dtype is object and field == "solution":  # the stored genomes
                assert all(a is b for a, b in zip(got, want, strict=True))
            else:
                np.testing.assert_array_equal(got, want)
                np.testing.assert_array_equal(got, elites[field])
    # both generators are where pyribs leaves them: the next draws agree too
    np.testing.assert_array_equal(archive._rng.random(5), twin._rng.random(5))


def test_sample_cells_of_an_empty_archive_raises_as_sample_elites_does() -> None:
    archive = qdmod.tasks.make("sphere", dim=4).descriptor_space.make_archive(4, np.float64)
    with pytest.raises(IndexError, match="No elements"):
        sample_cells(archive, 3)
    with pytest.raises(IndexError, match="No elements"):
        archive.sample_elites(3)


def test_an_archive_that_draws_its_own_way_is_asked_to_draw() -> None:
    class EveryOther(GridArchive):
        def sample_elites(self, n, replace=True):
            cells = self._store.occupied_list[::2][:n]
            return self._store.retrieve(cells)[1]

    space = qdmod.tasks.make("sphere", dim=4).descriptor_space
    archive = EveryOther(solution_dim=4, dims=space.resolution,
                         ranges=list(zip(space.lower, space.upper, strict=True)))
    archive.add(np.zeros((3, 4)), np.ones(3), np.array([[-9.0, -9.0], [0.0, 0.0], [9.0, 9.0]]))
    # its own draw gives 2 of the 3 elites where pyribs' would give the 5 asked for
    np.testing.assert_array_equal(sample_cells(archive, 5), archive._store.occupied_list[::2])
