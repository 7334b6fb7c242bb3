"""The original framework's defects as named ablations of the paper suite."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

from qdmod.paper.ablations import ABLATIONS, ablated_params, ablated_physics, get_ablations
from qdmod.paper.plan import SURROGATE_TASK, plan
from qdmod.paper.runner import make_task
from qdmod.paper.scales import SCALES
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.physics import DEFAULT_PHYSICS, Physics
from qdmod.strategies import make_strategy

PHYSICS_ABLATIONS = [a.name for a in ABLATIONS.values() if a.physics]


def test_every_ablation_names_a_real_strategy_parameter() -> None:
    for ablation in ABLATIONS.values():
        if ablation.strategy is None:
            continue  # a physics defect: test_every_physics_ablation_...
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


def test_every_physics_ablation_changes_real_physics_settings() -> None:
    assert {"contact-erp-zero", "base-friction", "original-solver"} <= set(PHYSICS_ABLATIONS)
    known = {f.name for f in fields(Physics)}
    for name in PHYSICS_ABLATIONS:
        ablation = ABLATIONS[name]
        assert ablation.strategy is None and ablation.changes == "every run"
        for field, value in ablation.physics.items():
            assert field in known, f"{name}: Physics has no {field}"
            assert getattr(DEFAULT_PHYSICS, field) != value, f"{name} is on by default"


def test_a_physics_ablation_changes_the_physics_of_every_robot_run() -> None:
    scale = SCALES["smoke"]
    plain = plan(scale, ("performance", "sweep"))
    ablated = plan(scale, ("performance", "sweep"), ablations=("original-solver",))
    assert [s.key for s in plain] == [s.key for s in ablated]
    for before, after in zip(plain, ablated, strict=True):
        assert before.strategy_params == after.strategy_params
        physics = make_task(after).physics
        assert (physics.solver_iterations, physics.cone_friction) == (50, True)
        assert make_task(before).physics == DEFAULT_PHYSICS
    with pytest.raises(ValueError, match="ablations disagree on the physics setting"):
        ablated_physics([replace(ABLATIONS["base-friction"], name="x",
                                             physics={"base_friction": 0.7}),
                         ABLATIONS["base-friction"]])


def test_the_surrogate_refuses_a_physics_ablation() -> None:
    with pytest.raises(ValueError, match="base-friction change the robot physics, and the "
                                         "surrogate task has none"):
        plan(SCALES["smoke"], ("performance",), SURROGATE_TASK, ablations=("base-friction",))


@pytest.mark.parametrize("name", PHYSICS_ABLATIONS)
def test_each_physics_ablation_reaches_pybullet_and_changes_a_walk(name: str) -> None:
    """Smoke: the ablated task simulates, its settings are in PyBullet, and seeded random
    robots walk otherwise than under the default physics."""
    import pybullet as p

    spec = next(s for s in plan(SCALES["smoke"], ("performance",), ablations=(name,))
                if s.strategy == "ga")
    ablated, default = make_task(spec), make_task(plan(SCALES["smoke"], ("performance",))[0])
    rng = np.random.default_rng(1)
    robots = [ablated.representation.random_one(rng) for _ in range(3)]
    walked = [ablated.simulate(robot).fitness for robot in robots]
    assert walked != [default.simulate(robot).fitness for robot in robots]
    robot = two_servo_walker()
    world = ablated.world
    engine = p.getPhysicsEngineParameters(physicsClientId=world.client)
    physics = ablated.physics
    # PyBullet reports the iterations, not the ERPs or the friction model (the walk
    # differing above is their evidence)
    assert engine["numSolverIterations"] == physics.solver_iterations
    assert physics == replace(DEFAULT_PHYSICS, **ABLATIONS[name].physics)
    handle = world.add(robot)
    try:
        base = p.getDynamicsInfo(handle.body, -1, physicsClientId=world.client)[1]
        assert base == pytest.approx(0.5 if name == "base-friction" else 0.9)
    finally:
        handle.remove()
