"""CuriosityEmitter as a pyribs user builds it: real-valued solutions, any archive (issue 29,
item 5)."""

from __future__ import annotations

import numpy as np
import pytest
from ribs.archives import CVTArchive, GridArchive, ProximityArchive, SlidingBoundariesArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler

from qdmod.representations import GaussianVector
from qdmod.strategies.archive_reads import ArchiveReader

DIM = 6


def sphere(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return -np.sum((x - 0.5) ** 2, axis=1), np.clip(x[:, :2], -1, 1)


def grid(seed: int = 3) -> GridArchive:
    return GridArchive(solution_dim=DIM, dims=(10, 10), ranges=[(-1, 1)] * 2, seed=seed)


def asked(archive, emitter, iterations: int = 25) -> np.ndarray:
    scheduler = Scheduler(archive, [emitter])
    out = []
    for _ in range(iterations):
        solutions = scheduler.ask()
        out.append(solutions)
        scheduler.tell(*sphere(solutions))
    return np.concatenate(out)


def test_it_is_exported_from_qdmod_strategies() -> None:
    from qdmod.strategies import CuriosityEmitter
    from qdmod.strategies.curiosity_emitter import CuriosityEmitter as defined

    assert CuriosityEmitter is defined
    assert "CuriosityEmitter" in __import__("qdmod").strategies.__all__


@pytest.mark.parametrize("start", [
    {"x0": np.zeros(DIM)},
    {"x0": np.full(DIM, 0.3), "bounds": [(-0.5, 0.5)] * DIM},
    {"initial_solutions": np.linspace(-1, 1, 5 * DIM).reshape(5, DIM),
     "lower_bounds": np.full(DIM, -0.8), "upper_bounds": np.full(DIM, 0.9)},
])
def test_uniform_selection_asks_exactly_what_gaussian_emitter_asks(start) -> None:
    from qdmod.strategies import CuriosityEmitter

    archive = grid()
    ours = asked(archive, CuriosityEmitter(archive, sigma=0.2, batch_size=16, seed=4,
                                          selection="uniform", **start))
    archive = grid()
    theirs = asked(archive, GaussianEmitter(archive, sigma=0.2, batch_size=16, seed=4, **start))
    assert ours.shape == theirs.shape
    np.testing.assert_array_equal(ours, theirs)


def test_sigma_per_dimension_and_the_default_batch_are_pyribs() -> None:
    from qdmod.strategies import CuriosityEmitter

    sigma = np.linspace(0.01, 0.5, DIM)
    a, b = grid(), grid()
    ours = CuriosityEmitter(a, sigma=sigma, x0=np.zeros(DIM), seed=1, selection="uniform")
    theirs = GaussianEmitter(b, sigma=sigma, x0=np.zeros(DIM), seed=1)
    assert ours.batch_size == theirs.batch_size == 64
    np.testing.assert_array_equal(asked(a, ours, 5), asked(b, theirs, 5))


def test_curiosity_selection_runs_in_a_scheduler_and_scores_parents() -> None:
    from qdmod.strategies import CuriosityEmitter

    archive = grid()
    emitter = CuriosityEmitter(archive, sigma=0.2, x0=np.zeros(DIM), batch_size=32, seed=4,
                               p_crossover=0.3)
    solutions = asked(archive, emitter, 40)
    assert solutions.shape == (40 * 32, DIM)
    assert emitter.curiosity.shape == (archive.cells,)
    assert emitter.curiosity.max() > 0 and emitter.curiosity.min() < 0


@pytest.mark.parametrize("selection", ["uniform", "curiosity"])
def test_the_private_and_the_public_reads_give_the_same_run(selection: str) -> None:
    from qdmod.strategies import CuriosityEmitter

    runs = []
    for public in (False, True):
        archive = grid()
        emitter = CuriosityEmitter(archive, sigma=0.2, x0=np.zeros(DIM), batch_size=16,
                                   seed=7, selection=selection, p_crossover=0.2)
        emitter._reader = ArchiveReader(archive, public=public)
        runs.append((asked(archive, emitter, 30), emitter.curiosity.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_the_batch_rule_and_reading_the_archive_back_agree() -> None:
    """On a GridArchive, the outcome by pyribs' batch rule is the outcome read back."""
    from qdmod.strategies import CuriosityEmitter

    runs = []
    for batch_rule in (True, False):
        archive = GridArchive(solution_dim=DIM, dims=(4, 4), ranges=[(-1, 1)] * 2, seed=2)
        emitter = CuriosityEmitter(archive, sigma=0.3, x0=np.zeros(DIM), batch_size=40,
                                   seed=8, p_crossover=0.5)
        emitter._batch_rule = batch_rule
        scheduler = Scheduler(archive, [emitter])
        inserted = []
        for _ in range(30):  # 40 children on 16 cells: many siblings share a cell
            solutions = scheduler.ask()
            # a coarse objective: ties between siblings are common
            objective = np.round(sphere(solutions)[0], 1)
            scheduler.tell(objective, sphere(solutions)[1])
            inserted.append(emitter.last_inserted.copy())
        runs.append((np.concatenate(inserted), emitter.curiosity.copy()))
    assert runs[0][0].sum() > 0
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("make", [
    lambda: CVTArchive(solution_dim=DIM, centroids=50, ranges=[(-1, 1)] * 2, seed=1),
    lambda: SlidingBoundariesArchive(solution_dim=DIM, dims=(10, 10), ranges=[(-1, 1)] * 2,
                                     remap_frequency=50, seed=1),
    lambda: ProximityArchive(solution_dim=DIM, measure_dim=2, k_neighbors=3,
                             novelty_threshold=0.1, seed=1),
], ids=["cvt", "sliding-boundaries", "proximity"])
def test_it_runs_on_other_pyribs_archives(make) -> None:
    from qdmod.strategies import CuriosityEmitter

    archive = make()
    emitter = CuriosityEmitter(archive, sigma=0.2, x0=np.zeros(DIM), batch_size=16, seed=4,
                               p_crossover=0.2)
    scheduler = Scheduler(archive, [emitter])
    for _ in range(30):
        solutions = scheduler.ask()
        objective, measures = sphere(solutions)
        scheduler.tell(objective, measures)
        # what the emitter counts as inserted is in the archive now, one per cell
        kept = np.flatnonzero(emitter.last_inserted)
        if len(kept):
            occupied, elites = archive.retrieve(measures[kept])
            assert occupied.all()
            np.testing.assert_array_equal(elites["solution"], solutions[kept])
            assert len(set(elites["index"].tolist())) == len(kept)
    assert len(archive) > 0
    assert emitter.curiosity.shape == (archive.cells,)  # grown with a ProximityArchive
    assert np.isfinite(emitter.curiosity).all() and emitter.curiosity.any()


def test_a_representation_still_varies_any_genome() -> None:
    from qdmod.strategies import CuriosityEmitter

    archive = grid()
    emitter = CuriosityEmitter(archive, representation=GaussianVector(DIM, sigma=0.2),
                               batch_size=8, init_size=12, seed=1)
    first = emitter.ask()
    assert first.shape == (12, DIM)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({}, "give sigma"),
    ({"sigma": 0.1}, "exactly one of x0 and initial_solutions"),
    ({"sigma": 0.1, "x0": np.zeros(DIM), "initial_solutions": np.zeros((2, DIM))},
     "exactly one of x0 and initial_solutions"),
    ({"sigma": 0.1, "x0": np.zeros(DIM + 1)}, r"x0 must have shape \(6,\)"),
    ({"sigma": -1.0, "x0": np.zeros(DIM)}, "sigma must be finite and non-negative"),
    ({"sigma": 0.1, "initial_solutions": np.zeros((2, DIM - 1))},
     "initial_solutions must have shape"),
    ({"sigma": 0.1, "x0": np.zeros(DIM), "representation": GaussianVector(DIM)},
     "sigma, x0 configure the Gaussian noise"),
    ({"sigma": 0.1, "x0": np.zeros(DIM), "initial_genomes": np.zeros((2, DIM))},
     "initial_genomes go with representation="),
    ({"sigma": 0.1, "x0": np.zeros(DIM), "batch_size": 0}, "batch_size"),
    ({"sigma": 0.1, "x0": np.zeros(DIM), "selection": "best"}, "selection must be one of"),
    ({"sigma": 0.1, "x0": np.zeros(DIM), "p_crossover": 2.0}, "p_crossover"),
])
def test_constructor_mistakes_are_clear_errors(kwargs, match) -> None:
    from qdmod.strategies import CuriosityEmitter

    with pytest.raises(ValueError, match=match):
        CuriosityEmitter(grid(), **kwargs)


def test_object_solutions_need_a_representation() -> None:
    from qdmod.strategies import CuriosityEmitter

    archive = GridArchive(solution_dim=(), dims=(3,), ranges=[(0, 1)], solution_dtype=object)
    with pytest.raises(ValueError, match="give a representation= for other genomes"):
        CuriosityEmitter(archive, sigma=0.1, x0=np.zeros(()))
