"""Lineage recording and checkpointing as ordinary callbacks, and the RunState behind
checkpoints: order, resume from user-given callbacks, temporary lineage, relative paths."""

from __future__ import annotations

import gc
import os
import pickle
import shutil
import tempfile

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.lineage import LineageRecorder
from qdmod.run.checkpoint_callback import Checkpointer
from qdmod.run.checkpoint_format import (
    CHECKPOINT_NAME,
    LEGACY_NAME,
    PREVIOUS_NAME,
    read_checkpoint,
    write_checkpoint,
)
from qdmod.run.state import RunState

PARAMS = {"init_size": 20, "batch_size": 20}
TASK = qdmod.tasks.Arm(dof=4)


class Order(qdmod.Callback):
    """Notes, after each batch, how many batches the lineage and the checkpoint hold."""

    def __init__(self) -> None:
        self.seen: list[tuple[int, int, int]] = []

    def on_batch(self, optimizer, batch, metrics) -> None:
        checkpoint = read_checkpoint(optimizer.run_dir)
        self.seen.append((optimizer.batches, optimizer.lineage_store.batches,
                          checkpoint["batches"]))


def tables(result: qdmod.Result) -> list[pd.DataFrame]:
    archive = result.archive.data(return_type="pandas").sort_values("index")
    return [result.metrics.drop(columns="elapsed_s"), archive.reset_index(drop=True),
            result.lineage.individuals(), result.lineage.events()]


def test_recorder_and_checkpointer_run_first_whatever_order_they_are_given_in(tmp_path) -> None:
    order = Order()
    opt = qdmod.Optimizer("ga", TASK, seed=1, run_dir=tmp_path, strategy_params=PARAMS,
                          callbacks=[order, Checkpointer(every=1),
                                     LineageRecorder(tmp_path / "lineage.sqlite")])
    assert [type(c) for c in opt.callbacks] == [LineageRecorder, Checkpointer, Order]
    opt.run(100)
    # After batch k the user's callback sees k batches recorded and checkpointed.
    assert order.seen == [(k, k, k) for k in range(1, 6)]
    assert opt.checkpoint_every == 1 and opt.lineage.path == tmp_path / "lineage.sqlite"


def test_a_run_with_callbacks_given_by_hand_resumes_to_the_uninterrupted_run(tmp_path) -> None:
    whole = qdmod.Optimizer("map-elites", TASK, seed=4, run_dir=tmp_path / "whole",
                            strategy_params=PARAMS).run(200)
    cut = qdmod.Optimizer("map-elites", TASK, seed=4, run_dir=tmp_path / "cut",
                          strategy_params=PARAMS, lineage=True,
                          callbacks=[Checkpointer(every=2)])
    cut.run(100)
    cut.close()
    resumed = qdmod.Optimizer.resume(tmp_path / "cut")
    assert [type(c) for c in resumed.callbacks] == [LineageRecorder, Checkpointer]
    assert resumed.checkpoint_every == 2 and resumed.batches == 5
    for a, b in zip(tables(whole), tables(resumed.run(200)), strict=True):
        pd.testing.assert_frame_equal(a, b)


def test_two_recorders_or_two_checkpointers_or_both_ways_at_once_are_errors(tmp_path) -> None:
    with pytest.raises(ValueError, match="at most one LineageRecorder"):
        qdmod.Optimizer("ga", TASK, callbacks=[LineageRecorder(), LineageRecorder()])
    with pytest.raises(ValueError, match="lineage=False"):
        qdmod.Optimizer("ga", TASK, lineage=False, callbacks=[LineageRecorder()])
    with pytest.raises(ValueError, match="checkpoint_every is given"):
        qdmod.Optimizer("ga", TASK, run_dir=tmp_path, checkpoint_every=2,
                        callbacks=[Checkpointer(every=3)])
    with pytest.raises(ValueError, match="needs a run_dir"):
        qdmod.Optimizer("ga", TASK, callbacks=[Checkpointer(every=3)])
    with pytest.raises(ValueError, match="checkpoint every must be an integer >= 1"):
        Checkpointer(every=0)
    with pytest.raises(TypeError, match="checkpoint every must be an integer"):
        Checkpointer(every=True)
    opt = qdmod.Optimizer("ga", TASK, run_dir=tmp_path, checkpoint_every=1,
                          strategy_params=PARAMS)
    opt.run(20)
    with pytest.raises(ValueError, match="do not pass them"):
        qdmod.Optimizer.resume(tmp_path, callbacks=[Checkpointer(every=1)])


def temporary_runs() -> set[str]:
    return {p for p in os.listdir(tempfile.gettempdir()) if p.startswith("qdmod-run-")}


def test_lineage_without_a_run_dir_is_removed_on_close_and_on_collection() -> None:
    before = temporary_runs()
    opt = qdmod.Optimizer("ga", TASK, seed=2, strategy_params=PARAMS)
    assert temporary_runs() == before  # nothing is made before the first batch
    result = opt.run(60)
    folder = result.lineage.path.parent
    assert folder.is_dir() and len(result.lineage.individuals()) == 60
    opt.close()
    assert not folder.exists() and temporary_runs() == before

    result = qdmod.Optimizer("ga", TASK, seed=2, strategy_params=PARAMS).run(60)
    folder = result.lineage.path.parent
    gc.collect()
    assert folder.is_dir()  # the result still holds the store
    del result
    gc.collect()
    assert not folder.exists() and temporary_runs() == before


def test_a_copied_run_folder_resumes_into_its_own_lineage(tmp_path) -> None:
    original = tmp_path / "original"
    opt = qdmod.Optimizer("ga", TASK, seed=3, run_dir=original, checkpoint_every=1,
                          strategy_params=PARAMS)
    opt.run(100)
    opt.close()
    assert read_checkpoint(original)["callbacks"]["lineage"]["path"] == "lineage.sqlite"
    shutil.copytree(original, tmp_path / "copy")
    resumed = qdmod.Optimizer.resume(tmp_path / "copy")
    resumed.run(200)
    resumed.close()
    assert qdmod.lineage.LineageStore(original / "lineage.sqlite").individuals().shape[0] == 100
    copy = qdmod.lineage.LineageStore(tmp_path / "copy" / "lineage.sqlite")
    assert len(copy.individuals()) == 200


def test_run_state_round_trips_and_reads_the_layout_before_it(tmp_path) -> None:
    opt = qdmod.Optimizer("ga", TASK, seed=5, run_dir=tmp_path, checkpoint_every=2,
                          strategy_params=PARAMS)
    opt.run(80)
    opt.close()
    data = read_checkpoint(tmp_path)
    again = RunState.from_data(data)
    assert (again.batches, again.evaluations, again.next_id) == (4, 80, 80)
    assert pickle.dumps(again.to_dict()["metrics"]) == pickle.dumps(data["metrics"])
    assert isinstance(again.strategy, qdmod.strategies.GA) and again.strategy.batch_size == 20

    # The pickled layout of checkpoint version 1 (qdmod 0.1): lineage and period at the
    # top, no counter, in checkpoint.pkl. It is read only when trusted.
    state = {"format": "qdmod.checkpoint", **again.to_dict()}
    old = {k: v for k, v in state.items() if k not in ("batches", "callbacks")}
    old.update(version=1, lineage=data["callbacks"]["lineage"], checkpoint_every=2,
               run_dir=str(tmp_path))
    old["lineage"]["path"] = str(tmp_path / "lineage.sqlite")
    for name in (CHECKPOINT_NAME, PREVIOUS_NAME):
        (tmp_path / name).unlink()
    (tmp_path / LEGACY_NAME).write_bytes(pickle.dumps(old, protocol=5))
    with pytest.raises(qdmod.UntrustedCheckpointError, match=r"checkpoint\.pkl is a pickle"):
        qdmod.Optimizer.resume(tmp_path)
    resumed = qdmod.Optimizer.resume(tmp_path, trust_checkpoint=True)
    assert (resumed.batches, resumed.checkpoint_every) == (4, 2)
    assert len(resumed.run(120).lineage.individuals()) == 120
    resumed.close()
    assert (tmp_path / CHECKPOINT_NAME).is_file()  # it goes on as data


@pytest.mark.parametrize("bad, message", [
    ({"batches": -1}, "'batches' must be an int >= 0"),
    ({"batches": True}, "'batches' must be an int"),
    ({"metrics": {}}, "'metrics' must be a list"),
    ({"callbacks": {"lineage": {"path": 3, "genomes": None, "previous_ids": []}}},
     "lineage path must be a path"),
    ({"callbacks": {"mystery": {}}}, "unknown callback 'mystery'"),
    ({"callbacks": {"checkpointer": {"every": 0}}}, "'checkpoint_every' must be >= 1"),
])
def test_a_checkpoint_with_a_bad_run_state_is_refused_naming_the_entry(tmp_path, bad,
                                                                       message) -> None:
    opt = qdmod.Optimizer("ga", TASK, seed=5, run_dir=tmp_path, checkpoint_every=1,
                          strategy_params=PARAMS)
    opt.run(20)
    opt.close()
    state = {**read_checkpoint(tmp_path), **bad}
    (tmp_path / PREVIOUS_NAME).unlink()
    write_checkpoint(tmp_path / CHECKPOINT_NAME, state)
    (tmp_path / PREVIOUS_NAME).unlink()
    with pytest.raises(qdmod.run.checkpoint_format.CheckpointError, match=message):
        qdmod.Optimizer.resume(tmp_path)


def test_run_refuses_a_bool_or_a_float_budget() -> None:
    opt = qdmod.Optimizer("ga", TASK, lineage=False, strategy_params=PARAMS)
    for bad in (True, 20.0, np.float64(20)):
        with pytest.raises(TypeError, match="evaluations must be an integer"):
            opt.run(bad)
    with pytest.raises(ValueError, match="evaluations must be an integer >= 1, got 0"):
        opt.run(0)
    assert opt.run(np.int64(20)).metrics.shape[0] == 1
