"""``qdmod audit`` and the physics settings every robot run records."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import qdmod
from qdmod.robots.audit import VERDICTS, audit_run
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.physics import DEFAULT_PHYSICS, LEGACY_PHYSICS, Physics

from helpers import as_before_manifests


def qdmod_cmd(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "qdmod.cli", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def robot_run(out: Path, physics: Physics, seed: int = 2, evaluations: int = 30) -> Path:
    """A small saved robot run (1 + 0.5 s evaluations) under ``physics``."""
    task = Locomotion(sim_seconds=1.0, warmup_seconds=0.5, physics=physics)
    with qdmod.Optimizer("map-elites", task, seed=seed, run_dir=out,
                         strategy_params={"batch_size": 10, "init_size": 10}) as opt:
        opt.run(evaluations=evaluations).save(out)
    return out


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return robot_run(tmp_path_factory.mktemp("default") / "run", DEFAULT_PHYSICS)


def test_a_run_records_its_physics(default_run: Path) -> None:
    config = json.loads((default_run / "config.json").read_text())
    assert config["task"]["physics"] == DEFAULT_PHYSICS.config()
    assert config["versions"]["qdmod"] == qdmod.__version__


def test_audit_prints_a_verdict_per_robot_and_writes_a_table(default_run: Path) -> None:
    proc = qdmod_cmd("audit", str(default_run), "--top", "2", "--workers", "2")
    assert proc.returncode in (0, 1), proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert DEFAULT_PHYSICS.describe() in lines[0]
    assert lines[1].startswith("checks: still < 10 mm in 40 s")
    assert "1/360 s, 200 it, 1/480 s, 200 it, 1/960 s, 400 it" not in lines[1]
    assert "1/360 s, 200 it, 1/480 s, 200 it, 1/480 s, 400 it" in lines[1]
    assert "verdict" in lines[2]
    rows = lines[3:5]
    assert all(any(f" {v}" in row for v in VERDICTS) for row in rows), rows
    assert lines[5].endswith(f"-> {default_run / 'audit.csv'}")
    table = pd.read_csv(default_run / "audit.csv")
    walks = int((table["verdict"] == "walks").sum())
    assert lines[5].startswith(f"{walks} of 2 robots walk (trusted)")
    assert proc.returncode == (0 if walks == 2 else 1)
    population = pd.read_csv(default_run / "population.csv")
    assert list(table["id"]) == list(population.nlargest(2, "fitness")["id"])
    # Replayed under the run's own physics: exactly what the run recorded.
    assert (table["fitness"] == table["recorded"]).all()
    assert table["strict_fitness"].notna().all() and (table["penetration_mm"] >= 0).all()
    assert set(table["verdict"]) <= set(VERDICTS)
    assert (table["trusted"] == (table["verdict"] == "walks")).all()


def test_audit_of_a_qdmod_0_1_run_uses_the_physics_it_ran_under(tmp_path: Path) -> None:
    run = robot_run(tmp_path / "old", LEGACY_PHYSICS, seed=4, evaluations=20)
    as_before_manifests(run)                      # qdmod 0.1 wrote no manifest
    config = json.loads((run / "config.json").read_text())
    del config["task"]["physics"]                 # what qdmod 0.1 wrote: only the step
    config["task"]["timestep"] = 1 / 240
    (run / "config.json").write_text(json.dumps(config))
    seen = []
    table = audit_run(run, top=2, on_robot=seen.append)
    assert len(seen) == 2 and list(table["id"]) == [row["id"] for row in seen]
    assert (table["fitness"] == table["recorded"]).all()
    assert Locomotion.from_config(config["task"]).physics == LEGACY_PHYSICS


def test_audit_a_chosen_individual_from_the_lineage(default_run: Path) -> None:
    population = pd.read_csv(default_run / "population.csv")
    gone = sorted(set(range(30)) - set(population["id"]))[0]      # not in the final archive
    table = audit_run(default_run, ids=[gone])
    assert list(table["id"]) == [gone] and table["fitness"].notna().all()


def test_audit_errors_are_one_line(tmp_path: Path) -> None:
    sphere = tmp_path / "sphere"
    assert qdmod_cmd("run", "--task", "sphere", "--dim", "2", "--evaluations", "100",
                     "--out", str(sphere), "--no-progress").returncode == 0
    for target, expected in ((sphere, "not a run of an auditable task"),
                             (tmp_path / "missing", "no run directory")):
        proc = qdmod_cmd("audit", str(target))
        assert proc.returncode == 2  # audit's own: 1 means a robot does not walk
        lines = [line for line in proc.stderr.splitlines()
                 if not line.startswith("pybullet build time")]   # PyBullet's import banner
        assert len(lines) == 1 and lines[0].startswith("qdmod: error: "), proc.stderr
        assert expected in lines[0]


def test_analyse_refuses_to_pool_runs_of_different_physics(default_run: Path,
                                                           tmp_path: Path) -> None:
    other = robot_run(tmp_path / "other", Physics(solver_iterations=50), evaluations=20)
    proc = qdmod_cmd("analyse", str(default_run), str(other), "--out", str(tmp_path / "r"))
    assert proc.returncode == 1
    message = proc.stderr.strip()
    assert "different physics settings" in message and "50 solver iterations" in message
    assert str(default_run) in message and str(other) in message


def test_bench_paper_refuses_to_add_runs_to_a_suite_of_other_physics(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    (suite / "suite.json").write_text(json.dumps({"scale": "smoke", "commands": [],
                                                  "wall_seconds": 0.0}))   # qdmod 0.1
    proc = qdmod_cmd("bench", "paper", "--scale", "smoke", "--out", str(suite))
    assert proc.returncode == 1
    assert "other physics settings" in proc.stderr and "legacy-links" in proc.stderr
