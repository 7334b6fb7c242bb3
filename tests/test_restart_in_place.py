"""A run killed before its first checkpoint restarts in place, or is re-run.

A real ``qdmod run`` is SIGKILLed once its lineage holds a few batches and before any
checkpoint; its folder then holds ``config.json`` (written as the run starts), the
manifest, a partial ``lineage.sqlite`` and a stale ``run.lock``. ``qdmod resume`` starts
it again from the beginning (one warning line saying so) and ``qdmod run --overwrite``
re-runs it; both end exactly as an uninterrupted run with the same seed.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import qdmod
from qdmod.cli import main
from qdmod.lineage import LineageStore
from qdmod.run.manifest import MANIFEST_NAME

from helpers import as_before_manifests

RUN = ["run", "--strategy", "ga", "--task", "arm", "--dim", "4", "--batch-size", "20",
       "--init-size", "20", "--seed", "3", "--checkpoint-every", "100000", "--no-progress"]
BUDGET = "400"
#: The files of a run that do not depend on wall-clock time.
DETERMINISTIC = ("archive.csv", "config.json", "population.csv", "population_genomes.npy")


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder of a ``qdmod run`` SIGKILLed with batches recorded, before a checkpoint."""
    out = tmp_path_factory.mktemp("killed") / "run"
    proc = subprocess.Popen([sys.executable, "-m", "qdmod.cli", *RUN, "--evaluations",
                             "100000000", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                with LineageStore(out / "lineage.sqlite", readonly=True) as store:
                    if store.batches >= 3:
                        break
            except Exception:  # not there yet
                pass
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    names = {p.name for p in out.iterdir()}
    assert {"config.json", MANIFEST_NAME, "lineage.sqlite", "run.lock"} <= names, names
    assert not any(name.startswith("checkpoint") for name in names), names
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same run, uninterrupted, with the budget the restarts are given."""
    out = tmp_path_factory.mktemp("reference") / "run"
    assert main([*RUN, "--evaluations", BUDGET, "--out", str(out)]) == 0
    return out


def names(folder: Path) -> list[str]:
    """The folder's files (but the -wal and -shm that read-only SQLite readers leave)."""
    return sorted(p.name for p in folder.iterdir() if not p.name.endswith(("-wal", "-shm")))


def assert_same_run(folder: Path, reference: Path) -> None:
    """``folder`` holds exactly the results and lineage of ``reference``."""
    assert names(folder) == names(reference)
    for name in DETERMINISTIC:
        assert (folder / name).read_bytes() == (reference / name).read_bytes(), name
    metrics = [pd.read_csv(f / "metrics.csv").drop(columns="elapsed_s")
               for f in (folder, reference)]
    pd.testing.assert_frame_equal(*metrics)
    with LineageStore(folder / "lineage.sqlite", readonly=True) as mine, \
            LineageStore(reference / "lineage.sqlite", readonly=True) as theirs:
        pd.testing.assert_frame_equal(mine.individuals(), theirs.individuals())
        pd.testing.assert_frame_equal(mine.events(), theirs.events())
        assert mine.verify() == theirs.verify() == int(BUDGET) // 20


def test_resume_starts_a_run_killed_before_its_first_checkpoint_again(
        killed: Path, reference: Path, tmp_path: Path, capsys) -> None:
    copy = shutil.copytree(killed, tmp_path / "copy")
    with LineageStore(copy / "lineage.sqlite", readonly=True) as partial:
        assert partial.batches >= 3
    capsys.readouterr()
    assert main(["resume", str(copy), "--evaluations", BUDGET, "--no-progress"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert all(line.startswith("qdmod: warning: ") for line in err), err
    restart = [line for line in err if "has no checkpoint" in line]
    assert restart == [
        f"qdmod: warning: {copy} has no checkpoint (the run stopped before its first one): "
        f"starting it again from the beginning, as {copy / 'config.json'} describes it; its "
        f"partial lineage store {copy / 'lineage.sqlite'} is replaced"], err
    assert_same_run(copy, reference)


def test_run_overwrite_reruns_a_run_killed_before_its_first_checkpoint(
        killed: Path, reference: Path, tmp_path: Path, capsys) -> None:
    copy = shutil.copytree(killed, tmp_path / "copy")
    capsys.readouterr()
    assert main([*RUN, "--evaluations", BUDGET, "--out", str(copy)]) == 1
    assert "is not empty" in capsys.readouterr().err
    assert main([*RUN, "--evaluations", BUDGET, "--out", str(copy), "--overwrite"]) == 0
    assert_same_run(copy, reference)


def test_a_config_that_cannot_start_the_run_again_is_an_error_naming_it(
        killed: Path, tmp_path: Path, capsys) -> None:
    copy = shutil.copytree(killed, tmp_path / "copy")
    config = copy / "config.json"
    config.write_text(config.read_text().replace('"seed": 3', '"seed": 4'))
    capsys.readouterr()
    assert main(["resume", str(copy), "--evaluations", BUDGET, "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert err.endswith(f"qdmod: error: {config} does not match its SHA-256 in "
                        f"{copy / MANIFEST_NAME}: it was changed after the run wrote it; "
                        "restore it from a copy, or re-run the run\n"), err
    # A config.json of an older qdmod (and no manifest) does not say how to start again.
    (copy / MANIFEST_NAME).unlink()
    older = json.loads(config.read_text())
    del older["checkpoint_every"], older["lineage"], older["versions"]
    config.write_text(json.dumps(older))
    assert main(["resume", str(copy), "--evaluations", BUDGET, "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert err.endswith(f"qdmod: error: {config} does not describe a run that can start "
                        f"again (no 'checkpoint_every': written by an older qdmod), and {copy} "
                        f"has no checkpoint: re-run it with 'qdmod run ... --out {copy} "
                        "--overwrite'\n"), err
    assert (copy / "lineage.sqlite").stat().st_size > 0  # the partial lineage is kept


class Stop(Exception):
    """Raised by :class:`StopAfter` to stop a run as a crash would."""


class StopAfter(qdmod.Callback):
    """Stops the run after batch ``batch``."""

    def __init__(self, batch: int) -> None:
        self.batch = batch

    def on_batch(self, optimizer, batch, metrics) -> None:
        if metrics["batch"] == self.batch:
            raise Stop


@pytest.mark.parametrize("strategy", ["map-elites", "nsga2", "ga"])
def test_every_strategy_restarts_from_its_config_to_the_uninterrupted_run(
        strategy: str, tmp_path: Path) -> None:
    """The strategy's parameters go through config.json (JSON: tuples become lists)."""
    task = qdmod.tasks.Arm(dof=4)
    params = {"init_size": 20, "batch_size": 20}
    whole = qdmod.Optimizer(strategy, task, seed=9, run_dir=tmp_path / "whole",
                            strategy_params=params).run(200)
    run_dir = tmp_path / "stopped"
    with qdmod.Optimizer(strategy, task, seed=9, run_dir=run_dir, strategy_params=params,
                         callbacks=[StopAfter(3)]) as opt, pytest.raises(Stop):
        opt.run(200)
    with pytest.warns(RuntimeWarning, match="has no checkpoint"), \
            qdmod.Optimizer.resume(run_dir) as again:
        assert again.budget == 200 and again.evaluations == 0
        result = again.run(again.budget)
    pd.testing.assert_frame_equal(result.metrics.drop(columns="elapsed_s"),
                                  whole.metrics.drop(columns="elapsed_s"))
    pd.testing.assert_frame_equal(result.lineage.individuals(), whole.lineage.individuals())
    archive = [r.archive.data(return_type="pandas").sort_values("index").reset_index(drop=True)
               for r in (result, whole)]
    pd.testing.assert_frame_equal(*archive)
    assert {k: v for k, v in result.config.items() if k != "workers"} == \
        {k: v for k, v in whole.config.items() if k != "workers"}


@pytest.mark.filterwarnings("ignore:.*taking over the stale lock")
def test_a_config_whose_strategy_cannot_be_made_is_an_error_naming_it(killed: Path,
                                                                      tmp_path: Path) -> None:
    from qdmod.run.lock import check_unlocked

    copy = shutil.copytree(killed, tmp_path / "copy")
    as_before_manifests(copy)  # a folder of qdmod 0.1: config.json is not checked
    config = json.loads((copy / "config.json").read_text())
    config["strategy_params"]["elitism"] = -1
    (copy / "config.json").write_text(json.dumps(config))
    with pytest.raises(qdmod.RunFolderError, match=r"config\.json does not describe a run "
                                                   r"that can start again \(.*elitism"):
        qdmod.Optimizer.resume(copy)
    assert (copy / "lineage.sqlite").stat().st_size > 0  # the partial lineage is kept
    check_unlocked(copy)  # and the folder is free again
