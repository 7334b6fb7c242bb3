"""Every built-in strategy names its operators by their parents, so archives need not store them."""

from __future__ import annotations

import numpy as np
import pytest

import qdmod
from qdmod.individuals import NO_PARENT, operators_from_parents


def test_the_rule_names_no_parent_init_one_mutation_two_crossover() -> None:
    parents = np.array([[NO_PARENT, NO_PARENT], [4, NO_PARENT], [4, 7], [7, 7]])
    assert operators_from_parents(parents).tolist() == ["init", "mutation", "crossover",
                                                        "crossover"]
    assert operators_from_parents(np.empty((0, 2), dtype=np.int64)).shape == (0,)


@pytest.mark.parametrize("strategy", ["map-elites", "nsga2", "ga"])
def test_every_recorded_operator_is_the_one_its_parents_name(strategy: str, tmp_path) -> None:
    params = {"init_size": 40, "batch_size": 40}
    if strategy == "map-elites":
        params["p_crossover"] = 0.5  # all three operators occur
    with qdmod.Optimizer(strategy, qdmod.tasks.Sphere(dim=6), seed=2, run_dir=tmp_path,
                         strategy_params=params) as opt:
        result = opt.run(800)
        recorded = result.lineage.individuals()
    parents = recorded[["parent_0", "parent_1"]].fillna(NO_PARENT).to_numpy(dtype=np.int64)
    assert set(recorded["operator"]) == {"init", "mutation", "crossover"}
    assert recorded["operator"].tolist() == operators_from_parents(parents).tolist()
    # the final population's operators, derived from the archive for MAP-Elites, are the
    # ones recorded when each member was made
    made = dict(zip(recorded["id"], recorded["operator"], strict=True))
    population = result.population
    assert population["operator"].tolist() == [made[i] for i in population["id"]]
