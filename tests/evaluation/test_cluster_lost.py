"""A real Dask scheduler on 127.0.0.1 is SIGKILLed mid-run: the run stops, bounded, and resumes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.evaluation.evaluator import CLUSTER_TIMEOUT_ENV, Evaluator, default_cluster_timeout

distributed = pytest.importorskip("distributed")

BOUND = 10  # the test's cluster_timeout, seconds
RUN = ["--task", "locomotion", "--sim-seconds", "1", "--warmup-seconds", "0.25",
       "--batch-size", "20", "--init-size", "20", "--seed", "3", "--no-progress"]


def _wait_for(condition, seconds: float, what: str) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def test_a_killed_scheduler_stops_the_run_in_bounded_time_and_it_resumes(tmp_path) -> None:
    dask = str(Path(sys.executable).with_name("dask"))
    scheduler_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                  "--scheduler-file", str(scheduler_file), *common],
                                 stderr=subprocess.DEVNULL)
    procs = [scheduler]
    out = tmp_path / "d"
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [dask, "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                 "--no-nanny", "--host", "127.0.0.1", *common], stderr=subprocess.DEVNULL))
        _wait_for(scheduler_file.exists, 60, "the scheduler file")
        address = json.loads(scheduler_file.read_text())["address"]
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        env = {**os.environ, CLUSTER_TIMEOUT_ENV: str(BOUND)}
        run = subprocess.Popen(
            [sys.executable, "-m", "qdmod.cli", "run", *RUN, "--evaluations", "400",
             "--checkpoint-every", "1", "--scheduler", address, "--out", str(out)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(run)
        _wait_for(lambda: (out / "checkpoint.npz").exists() or run.poll() is not None, 240,
                  "the first checkpoint")
        assert run.poll() is None, run.communicate()
        scheduler.kill()  # kill -9, mid-batch
        killed = time.monotonic()
        _, stderr = run.communicate(timeout=BOUND + 60)
        took = time.monotonic() - killed
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=30)
    assert run.returncode == 1, stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("qdmod: error: lost the Dask scheduler at " + address), stderr
    assert "qdmod resume" in last
    assert took < BOUND + 15, took
    # The checkpoint written before the kill resumes locally to the uninterrupted result.
    assert not (out / "metrics.csv").exists()  # the killed run saved no result
    from qdmod.cli import main

    assert main(["resume", str(out), "--evaluations", "60", "--no-progress"]) == 0
    assert main(["run", *RUN, "--evaluations", "60", "--no-lineage",
                 "--out", str(tmp_path / "whole")]) == 0
    resumed = pd.read_csv(out / "metrics.csv")
    whole = pd.read_csv(tmp_path / "whole" / "metrics.csv")
    assert resumed["evaluations"].tolist() == [20, 40, 60]
    for column in ("qd_score", "best_fitness", "coverage"):
        assert resumed[column].tolist() == pytest.approx(whole[column].tolist(),
                                                         rel=0, abs=1e-9)


def test_the_cluster_timeout_is_configurable(monkeypatch) -> None:
    task = qdmod.tasks.Arm(dof=2)
    monkeypatch.delenv(CLUSTER_TIMEOUT_ENV, raising=False)
    assert default_cluster_timeout() == 60 and Evaluator(task).cluster_timeout == 60
    monkeypatch.setenv(CLUSTER_TIMEOUT_ENV, "7.5")
    assert Evaluator(task).cluster_timeout == 7.5
    assert Evaluator(task, cluster_timeout=3).cluster_timeout == 3
    monkeypatch.setenv(CLUSTER_TIMEOUT_ENV, "soon")
    with pytest.raises(ValueError, match="QDMOD_CLUSTER_TIMEOUT='soon'"):
        Evaluator(task)
    for bad in (0, -1, float("nan"), True, "5"):
        with pytest.raises(ValueError, match="cluster_timeout"):
            Evaluator(task, cluster_timeout=bad)


def test_a_closed_client_stops_a_batch_at_once(tmp_path) -> None:
    """A client closed before or during a run: a ClusterLostError, not a hang."""
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        client = distributed.Client(cluster)
        evaluator = Evaluator(qdmod.tasks.Arm(dof=2), executor=client, cluster_timeout=30)
        genomes = evaluator.task.representation.random(4, np.random.default_rng(0))
        assert len(evaluator.evaluate(genomes).fitness) == 4
        client.close()
        started = time.monotonic()
        with pytest.raises(qdmod.ClusterLostError, match="qdmod resume") as info:
            evaluator.evaluate(genomes)
        assert time.monotonic() - started < 5
        # the scheduler it lost is named, though a closed client no longer knows it
        assert f"lost the Dask scheduler at {cluster.scheduler_address}:" in str(info.value)
