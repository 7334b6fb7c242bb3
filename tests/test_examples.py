"""Every script in examples/ runs, as a user would run it, at the smoke budget.

Each example is a real subprocess (``QDMOD_EXAMPLE_BUDGET=smoke python examples/X.py
OUT``) whose printed figures and written files are checked, so that no example rots.
The scripts run two at a time (the machine has two cores), all started with the first
test of this file; each test waits for its own.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pandas as pd
import pytest
from PIL import Image

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: Every example, the slowest first.
ORDER = ("dask_local_cluster", "analyse_run", "swap_strategies", "custom_strategy",
         "gym_controller_gif", "custom_task")
NUMBER = r"(-?[0-9.]+(?:e[-+]?[0-9]+)?|nan|inf|-inf)"


def run_example(name: str, directory: Path) -> tuple[str, Path]:
    """Runs ``examples/<name>.py OUT`` at the smoke budget in ``directory``.

    Returns its stdout and ``OUT`` (the scripts that write files write them there).
    """
    directory.mkdir(parents=True)
    out = directory / "out"
    env = {**os.environ, "QDMOD_EXAMPLE_BUDGET": "smoke", "PYTHONUNBUFFERED": "1"}
    done = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py"), str(out)],
                          cwd=directory, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, f"{name} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout, out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Future]]:
    base = tmp_path_factory.mktemp("examples")
    pool = ThreadPoolExecutor(max_workers=2)
    try:
        yield {name: pool.submit(run_example, name, base / name) for name in ORDER}
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def numbers(pattern: str, text: str) -> list[float]:
    """The numbers of the first match of ``pattern`` (``{n}`` stands for a number)."""
    match = re.search(pattern.replace("{n}", NUMBER), text)
    assert match, f"no {pattern!r} in:\n{text}"
    return [float(v) for v in match.groups()]


def test_every_example_has_a_test() -> None:
    tested = {name.removeprefix("test_") for name in globals() if name.startswith("test_")}
    scripts = {path.stem for path in EXAMPLES.glob("*.py")}
    assert scripts, "no examples found"
    assert scripts <= tested, f"examples without a test: {sorted(scripts - tested)}"
    assert scripts == set(ORDER), f"ORDER must list every example: {sorted(scripts)}"


def test_swap_strategies(runs: dict[str, Future]) -> None:
    out, _ = runs["swap_strategies"].result()
    for strategy in ("map-elites", "nsga2", "ga"):
        line = next(line for line in out.splitlines() if line.startswith(strategy + " "))
        best, coverage, qd = numbers(
            r"best fitness {n} m .* coverage {n} of reachable cells .* QD-score {n}", line)
        assert math.isfinite(best) and best >= 0.0
        assert 0.0 < coverage <= 1.0
        assert qd >= 0.0


def test_custom_task(runs: dict[str, Future]) -> None:
    out, out_dir = runs["custom_task"].result()
    filled, reachable, optimal, best = numbers(
        r"{n} of {n} reachable cells filled, {n} with a shortest walk; best fitness {n}", out)
    assert reachable == 221 and 0 < optimal <= filled <= reachable
    assert best == -1.0  # a one-move walk
    population = pd.read_csv(out_dir / "population.csv")
    genomes = [json.loads(line) for line in
               (out_dir / "population_genomes.jsonl").read_text().splitlines()]
    assert len(genomes) == len(population) == filled
    assert all(-f == len(moves) for f, moves in zip(population["fitness"], genomes, strict=True))
    assert json.loads((out_dir / "config.json").read_text())["task"]["name"] == "walks"
    assert "rebuilt from config.json: Walks(max_length=10)" in out


def test_custom_strategy(runs: dict[str, Future]) -> None:
    out, _ = runs["custom_strategy"].result()
    assert "elite-mutation" in out.splitlines()[0]
    for strategy in ("elite-mutation", "map-elites"):
        line = next(line for line in out.splitlines() if line.startswith(strategy + " "))
        best, coverage, qd = numbers(r"best fitness {n}\s+coverage {n}\s+QD-score {n}", line)
        assert 0.0 < best <= 100.0 and 0.0 < coverage <= 1.0 and qd > 0.0


def test_gym_controller_gif(runs: dict[str, Future]) -> None:
    out, out_dir = runs["gym_controller_gif"].result()
    distance, seconds, frames = numbers(r"walked {n} m in {n} s \(ok\); {n} frames", out)
    assert math.isfinite(distance) and seconds == 2.0
    with Image.open(out_dir / "walker.gif") as gif:
        assert gif.n_frames == frames > 10
        assert gif.size == (240, 180)
        assert gif.convert("L").getextrema()[0] < gif.convert("L").getextrema()[1]


def test_dask_local_cluster(runs: dict[str, Future]) -> None:
    out, out_dir = runs["dask_local_cluster"].result()
    assert "identical to the in-process run: True" in out
    evaluations, best = numbers(r"dask: {n} evaluations, best fitness {n} m", out)
    assert evaluations == 40 and math.isfinite(best)
    metrics = pd.read_csv(out_dir / "metrics.csv")
    assert metrics["best_fitness"].iloc[-1] == pytest.approx(best, abs=1e-4)
    config = json.loads((out_dir / "config.json").read_text())
    assert config["backend"] == "executor"


def test_analyse_run(runs: dict[str, Future]) -> None:
    out, out_dir = runs["analyse_run"].result()
    (fitness,) = numbers(r"best: id \d+, fitness {n}", out)
    assert math.isfinite(fitness)
    with Image.open(out_dir / "ancestry.png") as png:
        assert png.width > 300 and png.height > 200
    over_time = pd.read_csv(out_dir / "ancestry_over_time.csv")
    assert over_time["evaluations"].tolist() == [25, 50, 75, 100]
    assert (over_time["num_ancestors"] >= 0).all()
