"""The one-field reads of archive_reads against the pyribs reads they replace."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from ribs.archives import GridArchive

import qdmod
from qdmod.individuals import NO_PARENT
from qdmod.strategies.archive_reads import (
    ArchiveReader,
    cell_values,
    cells_of,
    field_at,
    follows_batch_rule,
    sample_cells,
)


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


# -- the public path of every read, and cells_of (issue 29, items 5 and 6) ---------------


@pytest.mark.parametrize("solution_dtype", [np.float64, object])
def test_the_public_path_of_every_read_gives_what_the_private_one_gives(solution_dtype) -> None:
    archive = filled(solution_dtype, seed=5)
    twin = copy.deepcopy(archive)
    private, public = ArchiveReader(archive), ArchiveReader(twin, public=True)
    assert private.private and not public.private
    for field, empty in (("id", NO_PARENT), ("objective", np.nan)):
        np.testing.assert_array_equal(private.cell_values(field, empty),
                                      public.cell_values(field, empty))
    for n in (1, 9, 200):
        cells = private.sample_cells(n)
        np.testing.assert_array_equal(cells, public.sample_cells(n))
        for field in ("id", "parents", "measures"):
            np.testing.assert_array_equal(private.field_at(field, cells),
                                          public.field_at(field, cells))
        mine = private.sample_fields(n, ("id",))
        theirs = public.sample_fields(n, ("id",))
        assert list(mine) == list(theirs) == ["index", "id"]
        for key in mine:
            np.testing.assert_array_equal(mine[key], theirs[key])
    empty_cell = int(np.flatnonzero(private.cell_values("id", NO_PARENT) == NO_PARENT)[0])
    with pytest.raises(IndexError, match="no elite"):
        public.field_at("id", np.array([empty_cell]))


def test_cells_of_is_index_of_on_measures_inside_at_and_beyond_the_bounds() -> None:
    archive = GridArchive(solution_dim=3, dims=(7, 5, 3), ranges=[(-1, 2), (0, 1), (-5, 5)])
    rng = np.random.default_rng(0)
    inside = rng.uniform([-1, 0, -5], [2, 1, 5], (500, 3))
    edges = np.array(np.meshgrid(*archive.boundaries)).reshape(3, -1).T  # every boundary
    beyond = rng.uniform(-20, 20, (200, 3))
    for measures in (inside, edges, beyond, inside[:1], inside[:0]):
        got = cells_of(archive, measures)
        want = archive.index_of(measures) if len(measures) else np.empty(0, np.int32)
        np.testing.assert_array_equal(got, want)


def test_cells_of_asks_an_archive_with_its_own_index_of() -> None:
    class Mirrored(GridArchive):
        def index_of(self, measures):
            return self.cells - 1 - super().index_of(measures)

    archive = Mirrored(solution_dim=1, dims=(4,), ranges=[(0, 1)])
    np.testing.assert_array_equal(cells_of(archive, np.array([[0.1], [0.9]])), [3, 0])


def test_only_archives_of_known_storage_are_read_privately() -> None:
    from ribs.archives import CVTArchive, ProximityArchive, SlidingBoundariesArchive

    known = [GridArchive(solution_dim=2, dims=(3, 3), ranges=[(0, 1)] * 2),
             CVTArchive(solution_dim=2, centroids=8, ranges=[(0, 1)] * 2, seed=1)]
    unknown = [SlidingBoundariesArchive(solution_dim=2, dims=(3, 3), ranges=[(0, 1)] * 2),
               ProximityArchive(solution_dim=2, measure_dim=2, k_neighbors=2,
                                novelty_threshold=0.1)]
    assert all(ArchiveReader(a).private and follows_batch_rule(a) for a in known)
    assert not any(ArchiveReader(a).private or follows_batch_rule(a) for a in unknown)
