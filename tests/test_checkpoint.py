"""Checkpoint and resume: a killed and resumed run ends exactly as an uninterrupted one."""

from __future__ import annotations

import signal
import textwrap

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.lineage import LineageStore
from qdmod.run.checkpoint_format import CheckpointError, read_checkpoint

from helpers import kill_when_ready

PARAMS = {"init_size": 40, "batch_size": 40}


def comparable(result: qdmod.Result) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    archive = result.archive.data(return_type="pandas").sort_values("index")
    return (
        result.metrics.drop(columns="elapsed_s"),
        archive.reset_index(drop=True),
        result.lineage.individuals(),
    )


def assert_same(a: qdmod.Result, b: qdmod.Result) -> None:
    for x, y in zip(comparable(a), comparable(b), strict=True):
        pd.testing.assert_frame_equal(x, y)
    pd.testing.assert_frame_equal(a.lineage.events(), b.lineage.events())


@pytest.mark.parametrize("strategy", ["map-elites", "nsga2", "ga"])
def test_resume_in_process_continues_bit_for_bit(strategy, tmp_path) -> None:
    task = qdmod.tasks.Arm(dof=6)
    whole = qdmod.Optimizer(strategy, task, seed=3, run_dir=tmp_path / "whole",
                            strategy_params=PARAMS).run(800)
    first = qdmod.Optimizer(strategy, task, seed=3, run_dir=tmp_path / "cut",
                            strategy_params=PARAMS, checkpoint_every=3)
    first.run(400)
    first.close()
    resumed = qdmod.Optimizer.resume(tmp_path / "cut")
    assert resumed.evaluations == 400
    assert_same(whole, resumed.run(800))


@pytest.mark.parametrize("strategy", ["map-elites", "ga"])
def test_a_run_killed_with_sigkill_resumes_to_the_uninterrupted_result(strategy,
                                                                        tmp_path) -> None:
    run_dir = tmp_path / "killed"
    total = 40 * 800  # long enough (a few seconds) that the kill lands mid-run
    script = textwrap.dedent(f"""
        import qdmod
        opt = qdmod.Optimizer({strategy!r}, qdmod.tasks.Sphere(dim=30), seed=5,
                              run_dir={str(run_dir)!r}, checkpoint_every=7,
                              strategy_params={PARAMS!r})
        opt.run({total})
    """)
    code = kill_when_ready(script, lambda: read_checkpoint(run_dir)["evaluations"] >= 40 * 30)
    assert code == -signal.SIGKILL, "the run finished before it could be killed"
    checkpointed = read_checkpoint(run_dir)["evaluations"]
    with LineageStore(run_dir / "lineage.sqlite", readonly=True) as store:
        assert len(store) >= checkpointed  # possibly batches beyond the checkpoint
    resumed = qdmod.Optimizer.resume(run_dir).run(total)
    whole = qdmod.Optimizer(strategy, qdmod.tasks.Sphere(dim=30), seed=5,
                            run_dir=tmp_path / "whole", strategy_params=PARAMS).run(total)
    assert_same(whole, resumed)
    ids = resumed.lineage.individuals()["id"]
    assert ids.is_unique and ids.tolist() == list(range(total))


def test_checkpoints_are_atomic_and_bad_ones_are_clear_errors(tmp_path) -> None:
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=1, run_dir=tmp_path,
                          checkpoint_every=1, strategy_params=PARAMS)
    opt.run(120)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".checkpoint")] == []
    assert read_checkpoint(tmp_path)["evaluations"] == 120
    opt.close()  # frees the run folder for the resumes below (one writer at a time)
    (tmp_path / "checkpoint.npz").write_bytes(b"PK\x03\x04garbage")
    (tmp_path / "checkpoint.previous.npz").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"checkpoint\.npz is corrupt.*previous\.npz"):
        qdmod.Optimizer.resume(tmp_path)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        qdmod.Optimizer.resume(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="checkpoint_every needs a run_dir"):
        qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=4), checkpoint_every=2)
    with pytest.raises(ValueError, match="checkpoint_every must be"):
        qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=4), run_dir=tmp_path, checkpoint_every=0)
    pending = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=4), run_dir=tmp_path / "p")
    pending.ask()
    with pytest.raises(RuntimeError, match="asked but not told"):
        pending.checkpoint()
    assert np.isfinite(opt.metrics["qd_score"]).all()


def test_resume_command_finishes_the_recorded_budget(tmp_path) -> None:
    from qdmod.cli import main

    out = tmp_path / "run"
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Arm(dof=4), seed=2, run_dir=out,
                          checkpoint_every=2, strategy_params=PARAMS)
    opt.budget = 400  # as `qdmod run --evaluations 400` records it
    for _ in range(4):
        opt.step()
    opt.close()
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert pd.read_csv(out / "metrics.csv")["evaluations"].iloc[-1] == 400
    whole = qdmod.Optimizer("map-elites", qdmod.tasks.Arm(dof=4), seed=2, lineage=False,
                            strategy_params=PARAMS).run(400)
    assert pd.read_csv(out / "metrics.csv")["qd_score"].tolist() == pytest.approx(
        whole.metrics["qd_score"].tolist(), rel=0, abs=1e-9)


def test_a_damaged_latest_checkpoint_falls_back_to_the_previous_one(tmp_path) -> None:
    task = qdmod.tasks.Arm(dof=4)
    opt = qdmod.Optimizer("ga", task, seed=8, run_dir=tmp_path, checkpoint_every=2,
                          strategy_params=PARAMS)
    opt.budget = 400
    for _ in range(6):  # checkpoints after batches 2, 4 and 6
        opt.step()
    opt.close()
    assert read_checkpoint(tmp_path)["evaluations"] == 240
    latest = tmp_path / "checkpoint.npz"
    latest.write_bytes(latest.read_bytes()[:100])  # truncated, as by a full disk
    with pytest.raises(CheckpointError, match="corrupt"):
        read_checkpoint(tmp_path, fall_back=False)
    with pytest.warns(RuntimeWarning, match=r"checkpoint\.npz is corrupt.*previous"):
        resumed = qdmod.Optimizer.resume(tmp_path)
    assert resumed.evaluations == 160
    whole = qdmod.Optimizer("ga", task, seed=8, run_dir=tmp_path / "whole",
                            strategy_params=PARAMS).run(400)
    assert_same(whole, resumed.run(400))


def test_a_checkpoint_that_cannot_be_written_is_a_clear_error(tmp_path) -> None:
    from qdmod.run.checkpoint_format import write_checkpoint

    blocker = tmp_path / "not-a-directory"
    blocker.write_text("a file where the run directory should be")
    with pytest.raises(CheckpointError, match="could not write checkpoint"):
        write_checkpoint(blocker / "checkpoint.npz", {"evaluations": 1})
    good = write_checkpoint(tmp_path / "checkpoint.npz", {"evaluations": 2})
    assert read_checkpoint(good)["evaluations"] == 2
