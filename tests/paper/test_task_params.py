"""The paper's robot-task parameters per strategy: one table, used by the plan and the CLI."""

from __future__ import annotations

import pytest

from qdmod.paper import PAPER_TASK_PARAMS, paper_task, paper_task_params
from qdmod.paper.plan import ROBOT_TASK, SURROGATE_TASK, plan
from qdmod.paper.runner import make_task
from qdmod.paper.scales import PAPER_STRATEGIES, get_scale
from qdmod.robots import Locomotion, SurrogateLocomotion


def test_the_table_is_the_robot_tasks_own() -> None:
    assert PAPER_TASK_PARAMS is Locomotion.strategy_params
    assert SurrogateLocomotion.strategy_params is Locomotion.strategy_params
    assert not hasattr(Locomotion, "paper")  # the deprecated alias is gone


def test_the_table_has_the_papers_strategies_and_values() -> None:
    assert set(PAPER_TASK_PARAMS) == set(PAPER_STRATEGIES)
    assert PAPER_TASK_PARAMS["map-elites"] == {"p_morph": 0.4, "p_ctrl": 1.0, "sigma": 0.005}
    assert PAPER_TASK_PARAMS["ga"] == PAPER_TASK_PARAMS["nsga2"] == {
        "p_morph": 0.2, "p_ctrl": 1.0, "sigma": 0.01}
    assert (ROBOT_TASK, SURROGATE_TASK) == (Locomotion.name, SurrogateLocomotion.name)


def test_params_by_alias_and_none_for_other_tasks_or_strategies() -> None:
    assert paper_task_params("qdsa") == PAPER_TASK_PARAMS["map-elites"]
    assert paper_task_params("mofd", "surrogate") == PAPER_TASK_PARAMS["nsga2"]
    assert paper_task_params("sofo", "sphere") == {}
    paper_task_params("qdsa")["p_morph"] = 0.9  # a copy
    assert PAPER_TASK_PARAMS["map-elites"]["p_morph"] == 0.4
    with pytest.raises(ValueError, match="unknown strategy 'cmaes'"):
        paper_task_params("cmaes")


def test_paper_task_makes_the_robot_task_with_them() -> None:
    task = paper_task("qdsa", terrain="wall", sim_seconds=3.0, sigma=0.05)
    assert isinstance(task, Locomotion) and task.terrain == "wall"
    assert (task.representation.p_morph, task.representation.sigma) == (0.4, 0.05)
    surrogate = paper_task("ga", "surrogate")
    assert isinstance(surrogate, SurrogateLocomotion)
    assert surrogate.representation.p_morph == 0.2
    with pytest.raises(ValueError, match="are for the tasks"):
        paper_task("ga", "sphere")


def test_a_strategy_the_paper_does_not_compare(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delitem(PAPER_TASK_PARAMS, "ga")  # as if the GA were a plugin
    assert paper_task_params("sofo") == {}
    with pytest.raises(ValueError, match=r"the paper has no parameters for strategy 'sofo'; "
                                         r"it has \['map-elites', 'nsga2'\]"):
        paper_task("sofo")


def test_the_plan_and_its_runner_use_the_table() -> None:
    for task in (ROBOT_TASK, SURROGATE_TASK):
        for spec in plan(get_scale("smoke"), ("performance", "sweep"), task):
            made = make_task(spec)
            assert made.name == task and made.terrain == spec.terrain
            expected = {**PAPER_TASK_PARAMS[spec.strategy], **spec.task_params}
            for key in ("p_morph", "p_ctrl", "sigma"):
                assert getattr(made.representation, key) == expected[key]
            if spec.experiment == "performance":
                assert {k: spec.task_params[k] for k in PAPER_TASK_PARAMS[spec.strategy]} \
                    == PAPER_TASK_PARAMS[spec.strategy]
