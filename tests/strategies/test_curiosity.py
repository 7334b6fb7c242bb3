"""Curiosity arithmetic and curiosity tournaments of the MAP-Elites strategy."""

from __future__ import annotations

import numpy as np
import pytest

import qdmod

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
