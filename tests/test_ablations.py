"""The original framework's defects as named ablations of the paper suite."""

from __future__ import annotations

import pytest

from qdmod.bench.ablations import ABLATIONS, ablated_params, get_ablations
from qdmod.bench.plan import SURROGATE_TASK, plan
from qdmod.bench.scales import SCALES
from qdmod.strategies import make_strategy


def test_every_ablation_names_a_real_strategy_parameter() -> None:
    for ablation in ABLATIONS.values():
        strategy = make_strategy(ablation.strategy)
        defaults = strategy.params()
        for name, value in ablation.params.items():
            assert name in defaults, f"{ablation.name}: {ablation.strategy} has no {name}"
            assert defaults[name] != value, f"{ablation.name} is on by default"


def test_an_ablation_changes_only_its_strategys_runs() -> None:
    scale = SCALES["smoke"]
    plain = plan(scale, ("performance",), SURROGATE_TASK)
    ablated = plan(scale, ("performance",), SURROGATE_TASK, ablations=("stale-diversity",))
    assert [s.key for s in plain] == [s.key for s in ablated]
    for before, after in zip(plain, ablated, strict=True):
        assert before.seed == after.seed and after.ablations == ("stale-diversity",)
        assert before.ablations == ()
        if before.strategy == "nsga2":
            assert after.strategy_params == {**before.strategy_params,
                                             "stale_diversity": True}
        else:
            assert after.strategy_params == before.strategy_params
    assert not any(s.strategy_params.get("stale_diversity") for s in plain)


def test_unknown_ablation_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown ablation.*'glide'.*stale-diversity"):
        get_ablations(["glide"])
    with pytest.raises(ValueError, match="unknown ablation"):
        plan(SCALES["smoke"], ("performance",), SURROGATE_TASK, ablations=("glide",))


def test_ablated_params_leave_their_input_alone() -> None:
    params = {"batch_size": 10}
    out = ablated_params("nsga2", params, get_ablations(["stale-diversity"]))
    assert out == {"batch_size": 10, "stale_diversity": True}
    assert params == {"batch_size": 10}
    assert ablated_params("ga", params, get_ablations(["stale-diversity"])) == params
