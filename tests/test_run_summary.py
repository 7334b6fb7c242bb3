"""What a finished or interrupted ``qdmod run`` / ``qdmod resume`` tells the user, and the
run files sorted best first."""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd

import qdmod
from qdmod.cli import main
from qdmod.robots import Locomotion
from qdmod.run.summary import finish_lines

from helpers import ctrl_c_reaches_it

SPHERE_RUN = ["run", "--task", "sphere", "--dim", "3", "--evaluations", "60", "--batch-size",
              "20", "--init-size", "20", "--seed", "1", "--no-progress"]


def test_a_run_ends_with_its_best_individual_its_files_and_the_next_commands(
        tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main([*SPHERE_RUN, "--out", str(out)]) == 0
    head, files, nexts, *commands = capsys.readouterr().out.strip().splitlines()[-4:]
    population = pd.read_csv(out / "population.csv")
    best = population.iloc[population["fitness"].to_numpy().argmax()]
    assert head.startswith("map-elites ran on sphere: 60 evaluations in ")
    assert f"best fitness {best.fitness:.4g}, individual {int(best.id)} " in head
    assert f"(measure_0 {best.measure_0:.4g}, measure_1 {best.measure_1:.4g})" in head
    assert re.search(r"coverage [0-9.]+ of the grid \([0-9.]+ of reachable cells\)", head)
    listed = files.removeprefix(f"files in {out}: ").split(", ")
    assert listed == sorted(p.name for p in out.iterdir() if p.is_file())
    assert nexts == "next:"  # then one command per line; no replay: a sphere
    assert commands == [f"  qdmod analyse {out} --out {out / 'analysis'}"]

    assert main(["resume", str(out), "--evaluations", "100", "--no-progress"]) == 0
    head = capsys.readouterr().out.strip().splitlines()[-4]
    assert head.startswith("map-elites resumed on sphere: 100 evaluations in ")


def test_population_and_archive_files_are_sorted_best_first(tmp_path) -> None:
    task = qdmod.tasks.Sphere(dim=3, resolution=4)
    opt = qdmod.Optimizer("ga", task, seed=2, lineage=False,
                          strategy_params={"batch_size": 10, "init_size": 10, "elitism": 1})
    result = opt.run(40)
    opt.close()
    result.save(tmp_path)
    population = pd.read_csv(tmp_path / "population.csv")
    assert population["fitness"].is_monotonic_decreasing
    assert sorted(population["id"]) == sorted(result.population["id"])
    genomes = np.load(tmp_path / "population_genomes.npy")
    by_id = {int(i): g for i, g in zip(result.population["id"], result.population["genome"],
                                       strict=True)}
    for i, genome in zip(population["id"], genomes, strict=True):  # still row for row
        np.testing.assert_array_equal(genome, by_id[int(i)])
    assert pd.read_csv(tmp_path / "archive.csv")["objective"].is_monotonic_decreasing


def test_a_robot_run_names_its_unit_and_how_to_replay_its_best(tmp_path) -> None:
    task = Locomotion(sim_seconds=0.3, warmup_seconds=0.1)
    with qdmod.Optimizer("map-elites", task, seed=1, run_dir=tmp_path,
                         strategy_params={"init_size": 4, "batch_size": 4}) as opt:
        result = opt.run(8)
        result.save(tmp_path)
        head, _, nexts, *commands = finish_lines(result, task, tmp_path)
    best = result.population.loc[result.population["fitness"].idxmax()]
    assert f"best fitness {best.fitness:.4g} m (distance walked), individual {int(best.id)} " \
        f"(rect_modules {best.rect_modules:.4g}, servo_modules {best.servo_modules:.4g})" in head
    assert nexts == "next:"
    assert commands == [f"  qdmod replay {tmp_path} --id {int(best.id)}",
                        f"  qdmod audit {tmp_path} --top 10",
                        f"  qdmod analyse {tmp_path} --out {tmp_path / 'analysis'}"]


def test_the_progress_bar_shows_the_batch_just_told(tmp_path) -> None:
    stream = io.StringIO()
    bar = qdmod.ProgressBar(total=30, file=stream, mininterval=0, ascii=True)
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=3), seed=1, lineage=False,
                          callbacks=[bar], strategy_params={"batch_size": 10, "init_size": 10})
    result = opt.run(30)
    opt.close()
    drawn = stream.getvalue().split("\r")
    first = next(i for i, part in enumerate(drawn) if "best=" in part)
    assert any("evaluating the first batch" in part for part in drawn[:first])
    for evaluations, best in zip(result.metrics["evaluations"], result.metrics["best_fitness"],
                                 strict=True):
        # the bar's count (unit_scale: "10.0/30.0") and the best after that batch beside it
        at = [part for part in drawn if f"{evaluations:.1f}/30.0" in part]
        assert at and f"best={best:.4g}" in at[-1], (evaluations, at)


def test_ctrl_c_says_how_to_resume(tmp_path) -> None:
    out = tmp_path / "run"
    run = subprocess.Popen(
        [sys.executable, "-m", "qdmod.cli", "run", "--task", "locomotion", "--sim-seconds", "2",
         "--warmup-seconds", "0.5", "--evaluations", "400", "--batch-size", "10",
         "--init-size", "10", "--seed", "1", "--no-progress", "--out", str(out)],
        stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": os.getcwd()},
        preexec_fn=ctrl_c_reaches_it)
    deadline = time.monotonic() + 120
    while not (out / "config.json").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=120)
    assert run.returncode == 130, err
    assert f"continue the run with 'qdmod resume {out}'" in err.strip().splitlines()[-1]


def test_after_ctrl_c_only_qdmods_own_teardown_errors_are_shown() -> None:
    """Objects whose ``__del__`` fails: another library's error is dropped, qdmod's shown."""
    script = "\n".join([
        "import sys",
        "from qdmod.run.summary import ignore_foreign_teardown",
        "def foreign_del(self): raise AttributeError('OutputString has no attribute _ptr')",
        "foreign_del.__module__ = 'llvmlite.binding.common'",
        "def own_del(self): raise AttributeError('Store has no attribute _db')",
        "own_del.__module__ = 'qdmod.lineage.store'",
        "sys.unraisablehook = ignore_foreign_teardown",
        "a, b = type('OutputString', (), {'__del__': foreign_del})(), "
        "type('Store', (), {'__del__': own_del})()",
        "del a, b",
    ])
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert "OutputString has no attribute" not in done.stderr, done.stderr
    assert "Store has no attribute _db" in done.stderr, done.stderr


def test_a_robot_run_ends_with_its_best_robots_median_over_fresh_starts(tmp_path) -> None:
    out = tmp_path / "robots"
    done = subprocess.run(
        [sys.executable, "-m", "qdmod.cli", "run", "--task", "locomotion", "--sim-seconds", "1",
         "--warmup-seconds", "0.5", "--evaluations", "10", "--batch-size", "5",
         "--init-size", "5", "--seed", "2", "--no-progress", "--samples", "2",
         "--out", str(out)], capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert done.returncode == 0, done.stderr
    head = done.stdout.strip().splitlines()[0]
    assert "best fitness" in head and "from 5 fresh starts 1 mm apart it walks" in head, head
    config = json.loads((out / "config.json").read_text())
    assert config["task"]["samples"] == 2        # --samples reached the task
