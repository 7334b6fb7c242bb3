"""The MuJoCo engine (issue 28, item 1): the same robots as PyBullet's, deterministic,
recorded in the task's config, and every failure an "unstable" row, never a crash.

Real MuJoCo throughout (the ``qdmod[mujoco]`` extra); the fidelity of its physics to
PyBullet's is not tested here beyond the gross checks (the walker walks, still robots
stay still, little penetration at rest): it is not yet studied.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.individuals import object_array
from qdmod.robots.audit import still
from qdmod.robots.collision import plan
from qdmod.robots.env import ModularRobotEnv
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.geometry import realise
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.mujoco_model import compile_model, excluded_pairs
from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS, MujocoPhysics
from qdmod.robots.mujoco_world import MujocoRobot, MujocoWorld, simulate
from qdmod.robots.operators import MorphologyRepresentation
from qdmod.robots.physics import physics_of_task
from qdmod.robots.simulation import World
from qdmod.robots.simulation import simulate as simulate_pybullet

mujoco = pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[2]
#: Deepest ground contact (m) of a still robot at rest. Measured with the default
#: settings on the walker and 8 random robots: 0.02 to 0.38 mm (PyBullet: under 1 mm).
REST_GROUND_PENETRATION = 1e-3
#: Deepest contact between two modules of a still robot (m): measured up to 1.24 mm;
#: issue 28's bound on module overlap is 5 mm.
REST_MODULE_OVERLAP = 5e-3


def random_robots(n: int, seed: int) -> list[Morphology]:
    rng = np.random.default_rng(seed)
    representation = MorphologyRepresentation()
    return [representation.random_one(rng) for _ in range(n)]


@pytest.fixture(scope="module")
def flat() -> MujocoWorld:
    return MujocoWorld("flat")


def test_the_same_genome_gives_the_same_bits(flat: MujocoWorld) -> None:
    walker, *others = [two_servo_walker(), *random_robots(3, 11)]
    first = simulate(flat, walker, sim_seconds=3.0, warmup_seconds=0.5, record_every=24)
    for other in others:
        simulate(flat, other, sim_seconds=1.0, warmup_seconds=0.5)
    again = simulate(flat, walker, sim_seconds=3.0, warmup_seconds=0.5, record_every=24)
    fresh = simulate(MujocoWorld("flat"), walker, sim_seconds=3.0, warmup_seconds=0.5,
                     record_every=24)
    for result in (again, fresh):
        assert result.status == "ok"
        assert result.fitness == first.fitness      # exactly, not approximately
        assert np.array_equal(result.info["end"], first.info["end"])
        assert result.trajectory is not None and first.trajectory is not None
        assert np.array_equal(result.trajectory.link_poses, first.trajectory.link_poses)


def test_descriptors_are_pybullets_for_seeded_random_robots(flat: MujocoWorld) -> None:
    with World("flat") as bullet:
        for genome in random_robots(5, 3):
            ours = simulate(flat, genome, sim_seconds=1.0, warmup_seconds=0.25)
            theirs = simulate_pybullet(bullet, genome, sim_seconds=1.0, warmup_seconds=0.25)
            assert ours.status == theirs.status == "ok", (ours.error, theirs.error)
            assert ours.descriptors == theirs.descriptors == realise(genome).counts
            assert ours.info["realised_modules"] == theirs.info["realised_modules"]
            assert ours.info["steps"] == theirs.info["steps"]


def test_the_two_servo_walker_walks_in_both_engines(flat: MujocoWorld) -> None:
    ours = simulate(flat, two_servo_walker())
    with World("flat") as bullet:
        theirs = simulate_pybullet(bullet, two_servo_walker())
    assert ours.status == theirs.status == "ok"
    assert ours.fitness > 0.1 and theirs.fitness > 0.1
    assert ours.info["displacement"][0] > 0.1    # along the root's +X, as in PyBullet


@pytest.mark.parametrize("terrain", ["wall", "ripple"])
def test_the_walker_runs_on_the_other_terrains(terrain: str) -> None:
    result = simulate(MujocoWorld(terrain), two_servo_walker(), sim_seconds=4.0)
    assert result.status == "ok" and result.fitness > 0.02


def still_run(world: MujocoWorld, genome: Morphology) -> tuple[float, dict[str, float]]:
    """The still robot's displacement over 10 s, and its deepest contacts after 2 s."""
    deepest = {"ground": 0.0, "modules": 0.0}

    def measure(robot: MujocoRobot, k: int) -> None:
        if k < 480:  # after a 2 s settling
            return
        data = robot.data
        for c in range(data.ncon):
            g1, g2 = data.contact.geom[c]
            inside = robot._robot_geom[g1] and robot._robot_geom[g2]
            key = "modules" if inside else "ground"
            deepest[key] = max(deepest[key], -float(data.contact.dist[c]))

    result = simulate(world, still(genome), sim_seconds=10.0, warmup_seconds=2.0,
                      on_step=measure)
    assert result.status == "ok", result.error
    return result.fitness, deepest


def test_still_robots_stay_still_and_barely_sink(flat: MujocoWorld) -> None:
    for genome in [two_servo_walker(), *random_robots(4, 5)]:
        moved, deepest = still_run(flat, genome)
        assert moved < 0.01        # the root moves under 1 cm in 10 s
        assert deepest["ground"] < REST_GROUND_PENETRATION, deepest
        assert deepest["modules"] < REST_MODULE_OVERLAP, deepest


def test_the_excluded_pairs_are_exactly_the_collision_plans_disabled_pairs(
        flat: MujocoWorld) -> None:
    for genome in [two_servo_walker(), *random_robots(6, 9)]:
        realisation = realise(genome)
        built = flat.mjcf(realisation)
        model = compile_model(built.xml)
        layout = plan(realisation)
        assert built.plan.disabled == layout.disabled
        assert excluded_pairs(model) == set(layout.disabled)
        # MuJoCo's parent filtering is off: only the exclusions filter body pairs.
        assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
        # one body per piece, a free base and one hinge per servo, the limits and force
        assert model.nbody == len(layout.pieces) + 1
        servos = realisation.counts[1]
        assert model.nv == 6 + servos and model.nu == servos
        hinges = model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
        assert np.all(model.jnt_range[hinges] == [-1.57, 1.57])
        assert np.all(model.actuator_forcerange == [-1.8, 1.8])
        # the masses are the realised modules' (0.1 kg a Rect, 0.165 kg a servo)
        rects, _ = realisation.counts
        assert math.isclose(float(model.body_mass.sum()), 0.1 * rects + 0.165 * servos)


def test_the_mujoco_task_records_its_engine_and_settings_and_round_trips() -> None:
    physics = MujocoPhysics(integrator="Euler", servo_kv=1.5, solref=(0.01, 1.0))
    task = Locomotion("ripple", sim_seconds=3.0, physics=physics, engine="mujoco")
    config = json.loads(json.dumps(task.config()))
    assert config["engine"] == "mujoco" and config["mujoco_version"] == mujoco.__version__
    assert config["physics"] == physics.config()
    assert set(config["physics"]) == set(MujocoPhysics.__dataclass_fields__)
    again = Locomotion.from_config(config)
    assert again.engine == "mujoco" and again.physics == physics
    assert again.config() == task.config()
    # a dict of settings works as the settings; the default ones by default
    assert Locomotion(engine="mujoco", physics=physics.config()).physics == physics
    assert Locomotion(engine="mujoco").physics == DEFAULT_MUJOCO_PHYSICS
    # MuJoCo settings are no PyBullet physics: replaying them in PyBullet is refused
    with pytest.raises(ValueError, match="'mujoco' engine"):
        physics_of_task(config)


def test_a_pybullet_task_config_is_what_it_was() -> None:
    config = Locomotion("flat").config()
    assert "engine" not in config and "mujoco_version" not in config
    assert set(config) == {"name", "terrain", "terrain_params", "sim_seconds",
                           "warmup_seconds", "physics", "p_morph", "p_ctrl", "sigma",
                           "max_modules", "max_depth", "samples", "start_jitter",
                           "heading_jitter", "start_stream"}
    assert Locomotion.from_config(config).engine == "pybullet"
    assert Locomotion(engine="pybullet").config() == config


def test_the_mujoco_task_evaluates_through_the_optimizer_reproducibly() -> None:
    def run() -> list[float]:
        task = Locomotion(sim_seconds=0.5, warmup_seconds=0.25, engine="mujoco")
        with qdmod.Optimizer("map-elites", task, seed=3, lineage=False,
                             strategy_params={"init_size": 8, "batch_size": 4}) as opt:
            result = opt.run(12)
        return result.population["fitness"].tolist()

    first = run()
    assert len(first) > 0 and first == run()


def test_unknown_engines_are_named() -> None:
    for make in (lambda: Locomotion(engine="bullet"),
                 lambda: ModularRobotEnv(engine="bullet")):
        with pytest.raises(ValueError, match="valid engines: pybullet, mujoco"):
            make()
    with pytest.raises(TypeError, match="MujocoPhysics"):
        Locomotion(engine="mujoco", physics=qdmod.robots.DEFAULT_PHYSICS)
    with pytest.raises(ValueError, match="unknown MuJoCo settings"):
        Locomotion(engine="mujoco", physics={"contact_erp": 0.2})


def test_the_command_line_chooses_the_engine() -> None:
    from qdmod.cli import build_parser, task_from_args

    def task(*argv: str) -> object:
        return task_from_args(build_parser().parse_args(["run", *argv, "--out", "unused"]))

    made = task("--task", "locomotion", "--engine", "mujoco")
    assert isinstance(made, Locomotion) and made.engine == "mujoco"
    assert task("--task", "locomotion").engine == "pybullet"
    with pytest.raises(ValueError, match="--engine"):
        task("--task", "sphere", "--engine", "mujoco")


def test_without_mujoco_the_engine_is_one_line_naming_the_extra() -> None:
    code = textwrap.dedent("""
        import sys
        sys.modules["mujoco"] = None
        import qdmod.robots
        try:
            qdmod.robots.Locomotion(engine="mujoco")
        except qdmod.MissingDependencyError as exc:
            print(str(exc))
        qdmod.robots.Locomotion()      # PyBullet needs no MuJoCo
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ("the MuJoCo engine (engine='mujoco') needs mujoco: "
                                   "pip install 'qdmod[mujoco]'")


def test_an_exploding_simulation_is_unstable_with_mujocos_message(
        flat: MujocoWorld, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    def explode(robot: MujocoRobot, k: int) -> None:
        if k == 100:
            robot.data.qvel[:] = np.nan

    result = simulate(flat, two_servo_walker(), sim_seconds=1.0, on_step=explode)
    assert result.status == "unstable" and math.isnan(result.fitness)
    assert result.error is not None and "MuJoCo: Nan, Inf or huge value in QVEL" in result.error
    assert result.descriptors == (3, 2)


def test_a_model_mujoco_rejects_is_unstable_not_raised(flat: MujocoWorld) -> None:
    realisation = realise(Morphology(Module("rect", children={"front": Module("servo")})))
    # A servo whose moving box weighs next to nothing: MuJoCo refuses the moving body.
    light = {id(b): replace(b, mass=1e-20) if b.part == "servo_moving" else b
             for b in realisation.boxes}
    modules = tuple(replace(m, boxes=tuple(light[id(b)] for b in m.boxes))
                    for m in realisation.modules)
    links = tuple(replace(g, boxes=tuple(light[id(b)] for b in g.boxes))
                  for g in realisation.links)
    broken = replace(realisation, modules=modules, links=links)
    result = simulate(flat, broken, sim_seconds=1.0)
    assert result.status == "unstable" and math.isnan(result.fitness)
    assert result.error is not None
    assert result.error.startswith("MuJoCo rejected the model: ")
    assert "mass and inertia of moving bodies" in result.error


def test_the_gymnasium_env_runs_on_mujoco() -> None:
    from gymnasium.utils.env_checker import check_env

    env = ModularRobotEnv(engine="mujoco")
    try:
        check_env(env, skip_render_check=True)
        env.reset(seed=0)
        for k in range(60):
            action = np.zeros(env.max_joints)
            action[:2] = 0.5 * np.sin(2.0 * k / 30 + np.array([0.0, 1.5 * np.pi])) - 0.5
            _, _, terminated, _, info = env.step(action)
            assert not terminated and info["status"] == "ok"
    finally:
        env.close()
    with pytest.raises(ValueError, match="render"):
        ModularRobotEnv(engine="mujoco", render_mode="rgb_array")


def test_workers_get_the_same_bits_as_the_process() -> None:
    task = Locomotion(sim_seconds=0.5, warmup_seconds=0.25, engine="mujoco")
    genomes = object_array(random_robots(4, 21))
    here = task.evaluate(genomes)
    with qdmod.evaluation.Evaluator(task, workers=2) as pool:
        there = pool.evaluate(genomes)
    assert np.array_equal(here.fitness, there.fitness, equal_nan=True)
    assert np.array_equal(here.descriptors, there.descriptors)


def test_a_mujoco_run_from_the_command_line_records_its_engine(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from qdmod.analysis.runs import check_same_physics, load_run
    from qdmod.cli import main

    def run(out: Path, *engine: str) -> None:
        assert main(["run", "--task", "locomotion", *engine, "--evaluations", "8",
                     "--init-size", "4", "--batch-size", "4", "--sim-seconds", "0.5",
                     "--warmup-seconds", "0.25", "--seed", "1", "--no-progress",
                     "--out", str(out)]) == 0

    out, bullet = tmp_path / "run", tmp_path / "bullet"
    run(out, "--engine", "mujoco")
    run(bullet)
    task = json.loads((out / "config.json").read_text())["task"]
    assert task["engine"] == "mujoco" and task["mujoco_version"] == mujoco.__version__
    assert MujocoPhysics.from_config(task["physics"]) == DEFAULT_MUJOCO_PHYSICS
    # never pooled with a PyBullet run; audited in MuJoCo, under its own settings
    with pytest.raises(ValueError, match="cannot be pooled"):
        check_same_physics([load_run(out), load_run(bullet)])
    capsys.readouterr()
    assert main(["audit", str(out), "--top", "1"]) in (0, 1)
    printed = capsys.readouterr().out.splitlines()
    assert DEFAULT_MUJOCO_PHYSICS.describe() in printed[0]
    assert "1/360 s, 100 it, 1/480 s, 100 it, 1/480 s, 200 it" in printed[1]
    table = pd.read_csv(out / "audit.csv")
    # the nominal replay is the recorded evaluation, bit for bit
    assert table["fitness"].tolist() == table["recorded"].tolist()
