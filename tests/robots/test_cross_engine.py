"""The cross-engine audit: robots of one engine's run audited in the other engine too."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("mujoco")

import qdmod
from qdmod.cli import main
from qdmod.robots.audit import VERDICTS, audit_starts, ladder
from qdmod.robots.cross_engine import (
    CROSS_ENGINE_VERDICTS,
    ENGINE_SPECIFIC,
    MUJOCO_OVER_PYBULLET,
    cross_engine_row,
    engine_ratio,
    ratio_band,
)
from qdmod.robots.encoding import from_json
from qdmod.robots.engines import (
    MUJOCO,
    PYBULLET,
    default_settings,
    engine_of_settings,
    other_engine,
    settings_of_task,
)
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS
from qdmod.robots.mujoco_world import MujocoWorld, simulate
from qdmod.robots.physics import DEFAULT_PHYSICS


def row(verdict: str, median: float, why: str = "") -> dict:
    return {"verdict": verdict, "median_fitness": median, "spread": 0.01, "why": why,
            "trusted": verdict == "walks"}


def test_a_robot_that_walks_in_both_within_the_band_walks() -> None:
    joined = cross_engine_row(row("walks", 0.5), row("walks", 0.8), MUJOCO)
    assert joined["verdict"] == "walks" and joined["trusted"]
    assert joined["engine_ratio"] == pytest.approx(1.6)
    assert not joined["engine_specific"] and joined["other_verdict"] == "walks"
    assert joined["own_verdict"] == "walks"


@pytest.mark.parametrize(("other", "why"), [
    (row("chaotic", 0.6, "spread 0.3 m"), "chaotic in mujoco (spread 0.3 m)"),
    (row("walks", 0.5 * MUJOCO_OVER_PYBULLET[0] / 2), "x the own engine's"),
    (row("walks", 0.5 * MUJOCO_OVER_PYBULLET[1] * 2), "x the own engine's"),
    (row("exploit", math.nan, "still failed"), "exploit in mujoco"),
])
def test_a_robot_that_walks_only_in_its_own_engine_is_engine_specific(
        other: dict, why: str) -> None:
    joined = cross_engine_row(row("walks", 0.5), other, MUJOCO)
    assert joined["verdict"] == ENGINE_SPECIFIC and not joined["trusted"]
    assert joined["engine_specific"] and why in joined["why"]
    assert joined["own_verdict"] == "walks"


def test_the_band_is_mujoco_over_pybullet_in_both_directions() -> None:
    low, high = MUJOCO_OVER_PYBULLET
    assert ratio_band(MUJOCO) == (low, high)
    assert ratio_band(PYBULLET) == pytest.approx((1 / high, 1 / low))
    # a robot whose MuJoCo median is just inside the band's upper end: inside, seen
    # from either engine's run
    pybullet = 0.4
    mujoco = pybullet * high * 0.99
    assert cross_engine_row(row("walks", mujoco), row("walks", pybullet),
                            PYBULLET)["verdict"] == "walks"
    assert cross_engine_row(row("walks", pybullet), row("walks", mujoco),
                            MUJOCO)["verdict"] == "walks"
    assert cross_engine_row(row("walks", pybullet), row("walks", mujoco / 0.9),
                            MUJOCO)["verdict"] == ENGINE_SPECIFIC


def test_an_untrusted_robot_keeps_its_own_verdict() -> None:
    joined = cross_engine_row(row("lucky start", 0.5, "recorded 0.9"), row("exploit", 0.0),
                              PYBULLET)
    assert joined["verdict"] == "lucky start" and joined["why"] == "recorded 0.9"
    assert not joined["engine_specific"]


def test_a_robot_that_stays_put_in_both_is_not_engine_specific() -> None:
    joined = cross_engine_row(row("walks", 0.004), row("walks", 0.0001), MUJOCO)
    assert joined["verdict"] == "walks"
    assert engine_ratio(0.0, 0.3) != engine_ratio(0.0, 0.3)  # NaN: no own distance


def test_the_engine_specific_verdict_comes_just_before_walks() -> None:
    assert CROSS_ENGINE_VERDICTS[-2:] == (ENGINE_SPECIFIC, "walks")
    assert set(CROSS_ENGINE_VERDICTS) - {ENGINE_SPECIFIC} == set(VERDICTS)


def test_engines_and_their_settings() -> None:
    assert other_engine(PYBULLET) == MUJOCO and other_engine(MUJOCO) == PYBULLET
    assert engine_of_settings(default_settings(MUJOCO)) == MUJOCO
    assert default_settings(PYBULLET) == DEFAULT_PHYSICS
    mujoco_task = Locomotion(engine=MUJOCO).config()
    assert settings_of_task(mujoco_task) == DEFAULT_MUJOCO_PHYSICS
    assert settings_of_task(Locomotion().config()) == DEFAULT_PHYSICS
    with pytest.raises(ValueError, match="unknown engine"):
        other_engine("bullet")


def test_mujocos_ladder_refines_the_step_and_then_the_solver() -> None:
    rungs = [settings for _, settings in ladder(DEFAULT_MUJOCO_PHYSICS)]
    assert [r.timestep for r in rungs] == pytest.approx(
        [1 / 360, 1 / 480, 1 / 480])
    assert [r.iterations for r in rungs] == [100, 100, 200]
    assert rungs[-1].tolerance == pytest.approx(DEFAULT_MUJOCO_PHYSICS.tolerance / 100)
    assert rungs[0].solref == DEFAULT_MUJOCO_PHYSICS.solref  # per second already


@pytest.fixture(scope="module")
def pybullet_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cross") / "run"
    task = Locomotion(sim_seconds=1.0, warmup_seconds=0.5)
    with qdmod.Optimizer("map-elites", task, seed=3, run_dir=out,
                         strategy_params={"batch_size": 10, "init_size": 10}) as opt:
        opt.run(evaluations=20).save(out)
    return out


def test_audit_engine_other_audits_a_pybullet_run_in_mujoco_too(
        pybullet_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["audit", str(pybullet_run), "--top", "2", "--engine", "other"]) in (0, 1)
    printed = capsys.readouterr().out.splitlines()
    assert printed[2].startswith("cross-engine: each robot audited again in mujoco")
    assert "other m" in printed[3] and "ratio" in printed[3]
    assert printed[-1].endswith(str(pybullet_run / "audit-mujoco.csv"))
    table = pd.read_csv(pybullet_run / "audit-mujoco.csv")
    assert len(table) == 2 and set(table["other_engine"]) == {MUJOCO}
    assert set(table["verdict"]) <= set(CROSS_ENGINE_VERDICTS)
    assert (table["trusted"] == (table["verdict"] == "walks")).all()
    # the other engine's median is MuJoCo's own over the audit's starts
    population = pd.read_csv(pybullet_run / "population.csv")
    run = qdmod.analysis.load_run(pybullet_run)
    try:
        genome = from_json(run.lineage.individual(int(table["id"][0]), genomes=True)
                           ["genome"])
    finally:
        run.close()
    world = MujocoWorld("flat")
    median = float(np.median([simulate(world, genome, 1.0, 0.5, start=s).fitness
                              for s in audit_starts(genome)]))
    assert table["other_median_fitness"][0] == median
    ratio = table["engine_ratio"][0]
    assert ratio == pytest.approx(median / table["median_fitness"][0]) or math.isnan(ratio)
    assert list(table["id"]) == list(population.nlargest(2, "fitness")["id"])
    # an engine of the run's own is the ordinary audit
    assert main(["audit", str(pybullet_run), "--top", "1", "--engine", "pybullet",
                 "--out", str(pybullet_run / "own.csv")]) in (0, 1)
    assert "other_engine" not in pd.read_csv(pybullet_run / "own.csv")
