"""Ancestors counted distinct and with multiplicity, on hand-built and recorded genealogies."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import sparse

import qdmod
from qdmod.analysis import Genealogy, population_ancestry
from qdmod.lineage import LineageStore

SPACE = qdmod.DescriptorSpace(("x", "y"), (0.0, 0.0), (4.0, 4.0), (4, 4))


def genealogy(parents: dict[int, tuple[int, int]]) -> Genealogy:
    """A genealogy of the given ``id: (parent_0, parent_1)`` links, -1 for none."""
    ids = sorted(parents)
    return Genealogy(pd.DataFrame({
        "id": ids,
        "parent_0": [parents[i][0] for i in ids],
        "parent_1": [parents[i][1] for i in ids],
        "fitness": np.ones(len(ids)),
        "x": np.full(len(ids), 0.5), "y": np.full(len(ids), 0.5),
    }), SPACE)


def counts(g: Genealogy, ids: list[int]) -> pd.DataFrame:
    """The two counts (and log10) of ``ids``, indexed by id."""
    return g.metrics(ids).set_index("id")[
        ["num_ancestors", "num_ancestors_multiplicity", "log10_ancestors_multiplicity"]]


#      0
#     / \
#    1   2      1 = mut(0), 2 = mut(0)
#     \ /
#      3        3 = cx(1, 2): 0 is reached along two paths
DIAMOND = {0: (-1, -1), 1: (0, -1), 2: (0, -1), 3: (1, 2)}


def test_a_diamond_has_three_distinct_ancestors_and_four_with_multiplicity() -> None:
    table = counts(genealogy(DIAMOND), [3, 1, 0])
    assert table.loc[3, "num_ancestors"] == 3  # 1, 2, 0
    assert table.loc[3, "num_ancestors_multiplicity"] == 4.0  # 1, 0 and 2, 0
    # the expanded tree of 3 has 5 nodes, 3 itself included
    assert table.loc[3, "log10_ancestors_multiplicity"] == pytest.approx(math.log10(5))
    assert table.loc[1].tolist() == pytest.approx([1, 1.0, math.log10(2)])
    assert table.loc[0].tolist() == [0, 0.0, 0.0]  # no ancestors: log10 of a tree of one


def test_the_counts_do_not_depend_on_the_order_the_ids_give() -> None:
    # The diamond with its ids reversed: every parent has a larger id than its child.
    reversed_ids = {3 - i: tuple(3 - p if p >= 0 else -1 for p in links)
                    for i, links in DIAMOND.items()}
    g = genealogy(reversed_ids)
    assert g.parent_first_order().tolist() == [3, 1, 2, 0]  # rows by generation depth
    table = counts(g, [0])
    assert table.loc[0, "num_ancestors"] == 3
    assert table.loc[0, "num_ancestors_multiplicity"] == 4.0


def test_a_crossover_of_an_individual_with_itself_has_one_parent() -> None:
    table = counts(genealogy({0: (-1, -1), 1: (0, -1), 2: (1, 1)}), [2])
    assert table.loc[2, "num_ancestors"] == 2
    assert table.loc[2, "num_ancestors_multiplicity"] == 2.0  # 1 and 0, once each


def test_an_unrecorded_parent_is_not_counted_either_way() -> None:
    table = counts(genealogy({5: (-1, -1), 6: (5, 99)}), [6])  # 99 never recorded
    assert table.loc[6, "num_ancestors"] == 1
    assert table.loc[6, "num_ancestors_multiplicity"] == 1.0


def test_a_deep_ladder_overflows_the_count_but_not_its_log10() -> None:
    # x_k = cx(x_{k-1}, y_{k-1}) and y_k likewise, from two founders: x_k has 2 (k + 1)
    # distinct ancestors and m_k = 2 (1 + m_{k-1}) = 2**(k + 1) - 2 with multiplicity.
    depth = 1100
    parents = {0: (-1, -1), 1: (-1, -1)}
    for k in range(1, depth + 1):
        parents[2 * k] = parents[2 * k + 1] = (2 * k - 2, 2 * k - 1)
    g = genealogy(parents)
    table = counts(g, [2 * 10, 2 * depth])
    assert table.loc[20, "num_ancestors"] == 20
    assert table.loc[20, "num_ancestors_multiplicity"] == 2.0**11 - 2
    assert table.loc[20, "log10_ancestors_multiplicity"] == pytest.approx(
        math.log10(2.0**11 - 1), rel=1e-12)
    assert table.loc[2 * depth, "num_ancestors"] == 2 * depth
    assert math.isinf(table.loc[2 * depth, "num_ancestors_multiplicity"])  # 2**1101 > 1.8e308
    assert table.loc[2 * depth, "log10_ancestors_multiplicity"] == pytest.approx(
        (depth + 1) * math.log10(2.0), rel=1e-12)  # log10(2**1101 - 1)


def test_parent_links_that_form_a_cycle_are_refused() -> None:
    with pytest.raises(ValueError, match="cycle"):
        counts(genealogy({0: (1, -1), 1: (0, -1)}), [0])


def _paths_by_generation(g: Genealogy, row: int) -> float:
    """Ancestors with multiplicity by counting paths one generation at a time.

    ``v @ A**k`` counts the paths of length ``k`` from ``row`` to every individual (``A``:
    child -> distinct parent, 0/1); their sum over ``k`` is the expanded tree's size.
    """
    child, slot = np.nonzero(g.parents >= 0)
    links = pd.DataFrame({"child": child, "parent": g.parents[child, slot]}).drop_duplicates()
    n = len(g.ids)
    to_parent = sparse.csr_matrix((np.ones(len(links)), (links["child"], links["parent"])),
                                  shape=(n, n))
    paths = sparse.csr_matrix(([1.0], ([0], [row])), shape=(1, n))
    total = 0.0
    while paths.nnz:
        paths = paths @ to_parent
        total += float(paths.sum())
    return total


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> LineageStore:
    """A GA run with crossover, so ancestries merge and ancestors are reached many ways."""
    folder = tmp_path_factory.mktemp("multiplicity") / "run"
    with qdmod.Optimizer("ga", qdmod.tasks.Arm(dof=4), seed=11, run_dir=folder,
                         strategy_params={"init_size": 20, "batch_size": 20}) as opt:
        opt.run(600)
    return LineageStore(folder / "lineage.sqlite", readonly=True)


def test_a_recorded_run_agrees_with_counting_paths_generation_by_generation(
        store: LineageStore) -> None:
    space = qdmod.tasks.Arm(dof=4).descriptor_space
    g = Genealogy.from_store(store, space)
    members = population_ancestry(store, space, genealogy=g)
    for member in members.itertuples():
        row = int(g._rows_of_recorded([member.id])[0])
        assert member.num_ancestors_multiplicity == _paths_by_generation(g, row), member.id
    assert (members["num_ancestors_multiplicity"] >= members["num_ancestors"]).all()
    assert (members["num_ancestors_multiplicity"] > members["num_ancestors"]).any()  # merged
    np.testing.assert_allclose(members["log10_ancestors_multiplicity"],
                               np.log10(1.0 + members["num_ancestors_multiplicity"]),
                               rtol=1e-12)
