"""Genealogy.ancestor_matrix: the members' ancestries, checked against the SQL ancestry."""

from __future__ import annotations

import numpy as np
import pytest

import qdmod
from qdmod.analysis import Genealogy
from qdmod.lineage import LineageStore


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> LineageStore:
    """A GA run with crossover (two parents), so ancestries merge and share ancestors."""
    folder = tmp_path_factory.mktemp("genealogy") / "run"
    task = qdmod.tasks.Arm(dof=4)
    with qdmod.Optimizer("ga", task, seed=7, run_dir=folder,
                         strategy_params={"init_size": 30, "batch_size": 30}) as opt:
        opt.run(1500)
    return LineageStore(folder / "lineage.sqlite", readonly=True)


def test_each_members_row_holds_exactly_its_sql_ancestry(store: LineageStore) -> None:
    space = qdmod.tasks.Arm(dof=4).descriptor_space
    genealogy = Genealogy.from_store(store, space)
    members = store.final_population()["id"].tolist()
    matrix = genealogy.ancestor_matrix(members).tocsr()
    crossed = 0
    for i, member in enumerate(members):
        ancestry = store.ancestry(member)
        expected = set(ancestry["id"].tolist()) - {member}
        assert set(genealogy.ids[matrix[i].indices].tolist()) == expected, member
        crossed += int((ancestry["parent_1"] >= 0).any())
    assert crossed > 0 and matrix.nnz > len(members)  # merging ancestries were tested


def test_the_bit_set_pass_equals_the_generation_by_generation_products(
        store: LineageStore) -> None:
    space = qdmod.tasks.Arm(dof=4).descriptor_space
    genealogy = Genealogy.from_store(store, space)
    rng = np.random.default_rng(0)
    members = rng.choice(genealogy.ids, 200, replace=False).tolist()
    members += members[:3]  # a member listed twice has the same row twice
    fast = genealogy.ancestor_matrix(members)
    slow = genealogy._ancestor_matrix_by_generations(
        genealogy._rows_of_recorded(members))
    assert (fast != slow).nnz == 0 and fast.nnz > 0


def test_an_id_that_was_never_recorded_is_a_key_error_naming_it(store: LineageStore) -> None:
    genealogy = Genealogy.from_store(store, qdmod.tasks.Arm(dof=4).descriptor_space)
    missing = int(genealogy.ids.max()) + 7
    with pytest.raises(KeyError, match=str(missing)):
        genealogy.ancestor_rows(missing)
    with pytest.raises(KeyError, match=str(missing)):
        genealogy.metrics([int(genealogy.ids[0]), missing])
    assert len(genealogy.ancestor_rows(int(genealogy.ids[0]))) == 0  # the first has none
