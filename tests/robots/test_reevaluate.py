"""``qdmod reevaluate``: a robot run's elites from fresh starts, the corrected archive."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.analysis.corrected import SUMMARY_FILE, TABLE_FILE, corrected_table
from qdmod.robots.audit import converged
from qdmod.robots.encoding import from_json
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.reevaluate import fresh_task, reevaluate_run


def qdmod_cmd(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "qdmod.cli", *args], capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small saved robot run (1 + 0.5 s evaluations)."""
    out = tmp_path_factory.mktemp("robots") / "run"
    task = Locomotion(sim_seconds=1.0, warmup_seconds=0.5)
    with qdmod.Optimizer("map-elites", task, seed=5, run_dir=out,
                         strategy_params={"batch_size": 10, "init_size": 10}) as opt:
        opt.run(evaluations=30).save(out)
    return out


def test_elites_are_replayed_from_fresh_starts_and_summarised(robot_run: Path) -> None:
    done = reevaluate_run(robot_run, samples=3, top=4, workers=2)
    table, summary = done.table, done.summary()
    population = pd.read_csv(robot_run / "population.csv")
    best = population.nlargest(4, "fitness")
    assert list(table["id"]) == list(best["id"])
    np.testing.assert_array_equal(table["recorded"], best["fitness"])
    # The medians are the fresh task's evaluations, whoever computes them.
    config = json.loads((robot_run / "config.json").read_text())["task"]
    fresh = fresh_task(config, samples=3)
    genomes = np.empty(4, dtype=object)
    lines = (robot_run / "population_genomes.jsonl").read_text().splitlines()
    by_id = dict(zip(population["id"], lines, strict=True))
    genomes[:] = [from_json(by_id[i]) for i in table["id"]]
    here = fresh.evaluate(genomes)
    np.testing.assert_array_equal(table["median"], here.fitness)
    assert (table["min"] <= table["median"]).all() and (table["median"] <= table["max"]).all()
    assert list(table[["rect_modules", "servo_modules"]].itertuples(index=False, name=None)) \
        == [tuple(d) for d in here.descriptors]
    # No fresh start is the nominal one: the medians are not the recorded values.
    assert (table["median"] != table["recorded"]).any()
    assert summary["corrected_qd_score"] == pytest.approx(table["median"].sum())
    assert summary["recorded_qd_score"] == pytest.approx(table["recorded"].sum())
    assert summary["corrected_best_fitness"] == table["median"].max()
    assert summary["recorded_best_median"] == table["median"].iloc[0]
    expected = np.mean([converged(m, r) for m, r in zip(table["median"], table["recorded"],
                                                        strict=True)])
    assert summary["reproduced_fraction"] == expected


def test_seeds_give_other_fresh_starts(robot_run: Path) -> None:
    one = reevaluate_run(robot_run, samples=2, top=2, seed=0).table["samples"]
    two = reevaluate_run(robot_run, samples=2, top=2, seed=1).table["samples"]
    again = reevaluate_run(robot_run, samples=2, top=2, seed=0).table["samples"]
    assert list(one) == list(again) and list(one) != list(two)


def test_the_command_writes_the_corrected_archive_and_analyse_shows_it(
        robot_run: Path, tmp_path: Path) -> None:
    proc = qdmod_cmd("reevaluate", str(robot_run), "--samples", "2", "--top", "3")
    assert proc.returncode == 0, proc.stderr
    assert "3 elites of" in proc.stdout and "corrected" in proc.stdout
    table = pd.read_csv(robot_run / TABLE_FILE)
    summary = json.loads((robot_run / SUMMARY_FILE).read_text())
    assert len(table) == summary["elites"] == 3 and summary["samples"] == 2
    rows = corrected_table([("run", "map-elites", robot_run)])
    assert rows["QD-score corrected"].iloc[0] == pytest.approx(table["median"].sum())
    report = qdmod_cmd("analyse", str(robot_run), "--out", str(tmp_path / "report"))
    assert report.returncode == 0, report.stderr
    text = (tmp_path / "report" / "report.md").read_text()
    assert "## Recorded and corrected fitness" in text and "QD-score corrected" in text


@pytest.mark.parametrize(("args", "message"), [
    (["--samples", "0"], "--samples"),
    (["--top", "-1"], "--top"),
])
def test_bad_arguments_are_named(robot_run: Path, args, message) -> None:
    proc = qdmod_cmd("reevaluate", str(robot_run), *args)
    assert proc.returncode == 2 and message in proc.stderr


def test_a_run_without_robots_is_refused(tmp_path: Path) -> None:
    sphere = tmp_path / "sphere"
    assert qdmod_cmd("run", "--task", "sphere", "--dim", "2", "--evaluations", "100",
                     "--out", str(sphere), "--no-progress").returncode == 0
    proc = qdmod_cmd("reevaluate", str(sphere))
    assert proc.returncode == 1 and "which is not auditable" in proc.stderr
    with pytest.raises(ValueError, match="samples"):
        reevaluate_run(sphere, samples=0)
