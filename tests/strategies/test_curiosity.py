"""Curiosity arithmetic and curiosity tournaments of the MAP-Elites strategy."""

from __future__ import annotations

import numpy as np
import pytest
from ribs.archives import GridArchive
from ribs.schedulers import Scheduler

import qdmod
from qdmod.individuals import NO_PARENT
from qdmod.representations import GaussianVector
from qdmod.strategies.curiosity_emitter import CuriosityEmitter

from helpers import LineTask


def make_optimizer(**params) -> qdmod.Optimizer:
    strategy = qdmod.strategies.MapElites(init_size=1, p_crossover=0.0, **params)
    return qdmod.Optimizer(strategy=strategy, task=LineTask(), seed=3)


def tell_cells(opt: qdmod.Optimizer, xs: list[float], fitness: list[float]):
    batch = opt.ask()
    assert len(batch) == len(xs)
    opt.tell(np.array(fitness), np.array(xs)[:, None])
    return batch


def curiosity_of(opt: qdmod.Optimizer) -> dict[int, float]:
    pop = opt.population()
    return dict(zip(pop["id"], pop["curiosity"], strict=True))


def test_two_children_in_one_cell_only_the_kept_one_counts() -> None:
    opt = make_optimizer(batch_size=3)
    tell_cells(opt, [0.5], [1.0])  # elite 0 in cell 0
    batch = tell_cells(opt, [5.5, 7.5, 7.6], [1.0, 2.0, 3.0])
    # With one elite, every child's parent is elite 0.
    assert (batch.parents[:, 0] == 0).all() and (batch.parents[:, 1] == -1).all()
    # Both children in cell 7 were "added" by pyribs' batch add, but only id 3 is kept:
    # +1 (cell 5) - 0.5 (id 2, lost to its sibling) + 1 (id 3) = 1.5.
    assert curiosity_of(opt) == {0: 1.5, 1: 0.0, 3: 0.0}


def test_replaced_parent_gets_no_credit_and_new_elite_starts_at_zero() -> None:
    opt = make_optimizer(batch_size=1)
    tell_cells(opt, [0.5], [1.0])
    tell_cells(opt, [0.6], [0.5])  # worse child in the parent's cell: not inserted
    assert curiosity_of(opt) == {0: -0.5}
    tell_cells(opt, [0.7], [2.0])  # better child replaces its parent
    assert curiosity_of(opt) == {2: 0.0}


def test_failed_child_counts_as_not_inserted() -> None:
    opt = make_optimizer(batch_size=2)
    tell_cells(opt, [0.5], [1.0])
    tell_cells(opt, [3.5, 4.5], [np.nan, 1.0])
    assert curiosity_of(opt) == {0: 0.5, 2: 0.0}
    assert opt.metrics["batch_failed"].tolist() == [0, 1]


def test_custom_reward_and_penalty() -> None:
    opt = make_optimizer(batch_size=2, curiosity_reward=2.0, curiosity_penalty=-1.0)
    tell_cells(opt, [0.5], [1.0])
    tell_cells(opt, [3.5, 0.6], [1.0, 0.0])
    assert curiosity_of(opt)[0] == 1.0


@pytest.mark.parametrize(("selection", "expected"), [("curiosity", 0.75), ("uniform", 0.5)])
def test_tournament_selects_the_curious_parent_at_the_expected_rate(
    selection: str, expected: float
) -> None:
    # Two elites: id 0 (curiosity 1) and id 1 (curiosity 0, after one failed child of 0).
    opt = make_optimizer(batch_size=1, selection=selection, tournament_size=2)
    tell_cells(opt, [0.5], [1.0])
    tell_cells(opt, [9.5], [1.0])  # child of 0 inserted: curiosity(0) = 1
    picks = []
    for _ in range(2000):
        batch = opt.ask()
        picks.append(batch.parents[0, 0])
        # Land every child in an empty cell with NaN: not inserted, archive unchanged...
        opt.tell(np.array([np.nan]), np.array([[5.0]]))
        # ...and undo the -0.5 so scores stay 1 and 0.
        opt.strategy.emitter.curiosity[opt.strategy.archive.index_of([[0.5], [9.5]])] = [1, 0]
    share = np.mean(np.array(picks) == 0)
    se = np.sqrt(expected * (1 - expected) / len(picks))
    assert abs(share - expected) < 4 * se


def test_curiosity_scores_separate_productive_parents_over_a_run() -> None:
    result = qdmod.Optimizer("qdsa", qdmod.tasks.Arm(dof=6, resolution=20), seed=5).run(6000)
    cur = result.population["curiosity"].to_numpy()
    assert cur.max() > 0 and cur.min() < 0
    # Scores are sums of +1 and -0.5 steps.
    assert np.allclose(np.round(cur * 2), cur * 2)


# --- the emitter in pyribs' own Scheduler loop ---------------------------------------


def line_scheduler(batch_size: int) -> tuple[GridArchive, CuriosityEmitter, Scheduler]:
    """A plain pyribs archive over [0, 10] (10 cells) with the emitter, one elite at first."""
    archive = GridArchive(solution_dim=1, dims=[10], ranges=[(0.0, 10.0)], seed=0)
    emitter = CuriosityEmitter(archive, representation=GaussianVector(1, sigma=1.0, x0=5.0),
                               batch_size=batch_size, init_size=1, seed=0)
    return archive, emitter, Scheduler(archive, [emitter])


def scheduler_step(scheduler: Scheduler, xs: list[float], fitness: list[float]) -> None:
    """One ask/tell of the Scheduler, landing the children at ``xs`` with ``fitness``."""
    assert len(scheduler.ask()) == len(xs)
    scheduler.tell(np.array(fitness), np.array(xs)[:, None])


def test_in_a_scheduler_a_parent_gains_reward_per_kept_child_and_penalty_per_other() -> None:
    archive, emitter, scheduler = line_scheduler(batch_size=4)
    scheduler_step(scheduler, [0.5], [1.0])  # the only elite, in cell 0
    assert len(scheduler.ask()) == 4
    assert (emitter.parent_cells[:, 0] == 0).all() and (emitter.parent_cells[:, 1] == -1).all()
    # New cell 5 (+1), worse than the parent in cell 0 (-0.5), lost to its sibling in
    # cell 7 although pyribs gives both status 1 or 2 (-0.5), kept in cell 7 (+1).
    scheduler.tell(np.array([1.0, 0.5, 2.0, 3.0]), np.array([[5.5], [0.6], [7.5], [7.6]]))
    assert emitter.parent_cells is None
    assert emitter.last_inserted.tolist() == [True, False, False, True]
    assert emitter.curiosity[archive.index_of([[0.5], [5.5], [7.5]])].tolist() == [1.0, 0, 0]
    assert emitter.curiosity.sum() == 1.0


def test_in_a_scheduler_a_replaced_parent_gets_no_credit_and_its_successor_starts_at_0() -> None:
    archive, emitter, scheduler = line_scheduler(batch_size=1)
    scheduler_step(scheduler, [0.5], [1.0])
    scheduler_step(scheduler, [0.6], [0.5])  # not inserted
    assert emitter.curiosity[0] == -0.5
    scheduler_step(scheduler, [0.7], [2.0])  # replaces its parent
    assert emitter.curiosity[0] == 0.0
    assert archive.retrieve_single([0.7])[1]["objective"] == 2.0


def test_in_a_scheduler_on_sphere_scores_follow_the_documented_rule() -> None:
    task = qdmod.tasks.Sphere(dim=4)
    space = task.descriptor_space
    archive = GridArchive(solution_dim=4, dims=space.resolution, seed=1,
                          ranges=list(zip(space.lower, space.upper, strict=True)))
    emitter = CuriosityEmitter(archive, representation=task.representation, batch_size=30,
                               init_size=30, p_crossover=0.5, seed=2)
    scheduler = Scheduler(archive, [emitter])

    def elites() -> dict[int, np.ndarray]:
        index, solution = archive.data(["index", "solution"], return_type="tuple")
        return dict(zip(index.tolist(), solution, strict=True))

    for _ in range(40):
        solutions = scheduler.ask()
        parents, expected, before = emitter.parent_cells.copy(), emitter.curiosity.copy(), elites()
        evaluated = task.evaluate(solutions)
        scheduler.tell(evaluated.fitness, evaluated.descriptors)
        after = elites()
        cells = archive.index_of(evaluated.descriptors)
        # Genomes are distinct, so a child is inserted iff its genome is its cell's elite,
        # and a parent is still an elite iff its cell's elite is unchanged.
        inserted = np.array([np.array_equal(after[c], x) for c, x in zip(cells, solutions,
                                                                        strict=True)])
        expected[cells[inserted]] = 0.0
        for child, (a, b) in enumerate(parents):
            for cell in ({a, b} - {NO_PARENT}):
                if np.array_equal(after[cell], before[cell]):
                    expected[cell] += 1.0 if inserted[child] else -0.5
        assert np.array_equal(emitter.last_inserted, inserted)
        assert np.array_equal(emitter.curiosity, expected)
    assert emitter.curiosity.max() > 0 > emitter.curiosity.min()


def test_the_outcome_read_by_id_and_by_pyribs_batch_rule_agree() -> None:
    task = qdmod.tasks.Sphere(dim=4)
    space = task.descriptor_space
    scores = []
    for archive in (GridArchive(solution_dim=4, dims=space.resolution, seed=1,
                                ranges=list(zip(space.lower, space.upper, strict=True))),
                    space.make_archive(4, np.float64, seed=1)):
        emitter = CuriosityEmitter(archive, representation=task.representation, batch_size=30,
                                   init_size=30, p_crossover=0.5, seed=2)
        scheduler = Scheduler(archive, [emitter])
        for step in range(30):
            solutions = scheduler.ask()
            evaluated = task.evaluate(solutions)
            n = len(solutions)
            fields = {} if not emitter.stores_ids else {
                "id": np.arange(step * 100, step * 100 + n),
                "parents": np.full((n, 2), NO_PARENT), "birth": np.zeros(n, dtype=np.int64)}
            scheduler.tell(evaluated.fitness, evaluated.descriptors, **fields)
        scores.append(emitter.curiosity)
    assert np.array_equal(*scores)
    assert scores[0].max() > 0 > scores[0].min()


def test_emitter_protocol_misuse_is_a_clear_error() -> None:
    _, emitter, _ = line_scheduler(batch_size=2)
    with pytest.raises(RuntimeError, match="without a pending ask"):
        emitter.tell(np.zeros((1, 1)), [1.0], [[0.5]], {"status": np.array([2])})
    with pytest.raises(ValueError, match="'id' field"):
        emitter.ask_offspring()
    emitter.ask()
    with pytest.raises(ValueError, match="told 2 children, asked 1"):
        emitter.tell(np.zeros((2, 1)), [1.0, 1.0], [[0.5], [1.5]], {"status": np.array([2, 2])})
    space = LineTask().descriptor_space
    with_ids = CuriosityEmitter(space.make_archive(1, np.float64), batch_size=1, init_size=1,
                                representation=GaussianVector(1, sigma=1.0, x0=5.0))
    with_ids.ask()
    with pytest.raises(ValueError, match="needs the batch's 'id' field"):
        with_ids.tell(np.zeros((1, 1)), [1.0], [[0.5]], {"status": np.array([0])})
