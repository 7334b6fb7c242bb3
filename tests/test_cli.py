"""The qdmod command, run as a real subprocess."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd


def qdmod_cmd(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "qdmod.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_run_writes_archive_population_metrics_and_config(tmp_path) -> None:
    out = tmp_path / "run"
    proc = qdmod_cmd("run", "--strategy", "qdsa", "--task", "arm", "--dim", "6",
                     "--evaluations", "2000", "--seed", "3", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "eval/s" in proc.stderr  # the progress bar
    assert "best=" in proc.stderr and "coverage=" in proc.stderr
    metrics = pd.read_csv(out / "metrics.csv")
    assert metrics["evaluations"].iloc[-1] == 2000
    assert len(pd.read_csv(out / "archive.csv")) == metrics["num_elites"].iloc[-1]
    assert len(pd.read_csv(out / "population.csv")) == metrics["num_elites"].iloc[-1]
    config = json.loads((out / "config.json").read_text())
    assert config["strategy"] == "map-elites" and config["seed"] == 3
    assert config["task"]["dof"] == 6


def test_bad_arguments_get_one_line(tmp_path, capsys) -> None:
    from qdmod.cli import main

    for args, expected in (
        (("run", "--strategy", "cmaes", "--out", str(tmp_path)), "unknown strategy 'cmaes'"),
        (("run", "--evaluations", "-5", "--out", str(tmp_path)), "positive integer"),
        (("run", "--task", "maze", "--out", str(tmp_path)), "invalid choice"),
        (("run", "--task", "sphere", "--dim", "1", "--out", str(tmp_path)), "dim must be"),
    ):
        try:
            code = main(list(args))
        except SystemExit as exit_:
            code = exit_.code
        assert code == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0], lines


def test_run_saves_a_rerun_recording_that_rerun_verifies(tmp_path) -> None:
    from pathlib import Path

    out = tmp_path / "run"
    proc = qdmod_cmd("run", "--task", "arm", "--dim", "4", "--evaluations", "1200",
                     "--seed", "1", "--no-progress", "--rerun-save", str(out / "r.rrd"),
                     "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rerun = Path(sys.executable).with_name("rerun")
    verify = subprocess.run([str(rerun), "rrd", "verify", str(out / "r.rrd")],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def test_view_of_a_directory_without_a_recording_is_one_line(tmp_path, capsys) -> None:
    from qdmod.cli import main

    assert main(["view", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "recording" in lines[0]
