"""The original framework's defects as named ablations of the paper suite."""

from __future__ import annotations

import pytest

from qdmod.paper.ablations import ABLATIONS, ablated_params, get_ablations
from qdmod.paper.plan import SURROGATE_TASK, plan
from qdmod.paper.scales import SCALES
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


def test_only_runs_the_ablations_leave_unchanged_are_shared(tmp_path) -> None:
    """A run is linked from the unablated suite only if neither it nor the population
    it starts from is changed: with a (hypothetical) ablation of QDSA, SOFO's and MOFD's
    own runs are shared, but not their transfers that continue QDSA's population."""
    import dataclasses
    import json

    from qdmod.paper.runner import COMPLETE, run_directory, share_unchanged_runs

    scale = SCALES["smoke"]
    plain = plan(scale, ("performance", "transfer"))
    ablated = [dataclasses.replace(
        s, ablations=("qdsa-defect",),
        strategy_params={**s.strategy_params, "defect": True}
        if s.strategy == "map-elites" else s.strategy_params) for s in plain]
    base, root = tmp_path / "base", tmp_path / "ablated"
    for spec in plain:
        run_directory(base, spec).mkdir(parents=True)
        (run_directory(base, spec) / COMPLETE).write_text(json.dumps({"key": spec.key}))
    linked = set(share_unchanged_runs(root, base, ablated, plain))
    expected = {s.key for s in plain if s.strategy != "map-elites"
                and s.source_strategy in (None, s.strategy)}
    assert linked == expected
    assert any(s.source_strategy == "map-elites" and s.strategy == "ga" for s in plain)
    for key in linked:
        assert (root / "runs" / key / COMPLETE).is_file()  # through the link
    # linking again changes nothing; a run already there is left alone
    assert share_unchanged_runs(root, base, ablated, plain) == []
