"""A real Dask scheduler and two workers on 127.0.0.1; one worker is SIGKILLed mid-run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pandas as pd
import pytest

import qdmod

distributed = pytest.importorskip("distributed")

PARAMS = {"init_size": 16, "batch_size": 16}


@pytest.fixture
def cluster(tmp_path):
    dask = str(Path(sys.executable).with_name("dask"))
    scheduler_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                  "--scheduler-file", str(scheduler_file), *common],
                                 stderr=subprocess.DEVNULL)
    workers = []
    try:
        for _ in range(2):
            workers.append(subprocess.Popen(
                [dask, "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                 "--no-nanny", "--host", "127.0.0.1", *common],
                stderr=subprocess.DEVNULL))
        for _ in range(300):
            if scheduler_file.exists():
                break
            threading.Event().wait(0.1)
        client = distributed.Client(scheduler_file=str(scheduler_file), timeout=60)
        client.wait_for_workers(2, timeout=60)
        yield client, workers
        client.close()
    finally:
        for proc in [*workers, scheduler]:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=30)


def test_a_killed_worker_costs_nothing(cluster, tmp_path) -> None:
    client, workers = cluster
    task = qdmod.robots.Locomotion(sim_seconds=2.0, warmup_seconds=0.25)
    opt = qdmod.Optimizer("map-elites", task, seed=4, executor=client,
                          run_dir=tmp_path / "dask", strategy_params=PARAMS)
    killer = threading.Timer(2.0, os.kill, (workers[0].pid, signal.SIGKILL))
    killer.start()
    try:
        result = opt.run(160)
    finally:
        killer.cancel()
    assert workers[0].wait(timeout=30) == -signal.SIGKILL
    assert result.metrics["evaluations"].iloc[-1] == 160
    frame = result.lineage.individuals()
    assert frame["id"].is_unique and frame["id"].tolist() == list(range(160))
    # Same seed, same result as in this process: the kill changed nothing.
    local = qdmod.Optimizer("map-elites", task, seed=4, lineage=False,
                            strategy_params=PARAMS).run(160)
    pd.testing.assert_frame_equal(result.metrics.drop(columns="elapsed_s"),
                                  local.metrics.drop(columns="elapsed_s"))
    assert (frame["status"] == "ok").mean() > 0.9


def test_cli_runs_on_an_existing_scheduler(cluster, tmp_path) -> None:
    from qdmod.cli import main

    client, _ = cluster
    address = client.scheduler.address
    out = tmp_path / "cli"
    assert main(["run", "--task", "arm", "--dim", "4", "--evaluations", "400", "--seed", "1",
                 "--init-size", "100", "--scheduler", address, "--no-progress",
                 "--out", str(out)]) == 0
    config = (out / "config.json").read_text()
    assert '"backend": "executor"' in config
    local = qdmod.Optimizer("map-elites", qdmod.tasks.Arm(dof=4), seed=1,
                            strategy_params={"init_size": 100}, lineage=False).run(400)
    assert pd.read_csv(out / "metrics.csv")["qd_score"].tolist() == pytest.approx(
        local.metrics["qd_score"].tolist(), rel=0, abs=1e-9)


def test_cli_resumes_a_run_on_an_existing_scheduler(cluster, tmp_path) -> None:
    """A run started locally continues on the cluster to the uninterrupted result."""
    from qdmod.cli import main

    client, _ = cluster
    out = tmp_path / "resumed"
    common = ["--task", "arm", "--dim", "4", "--seed", "2", "--init-size", "100",
              "--no-progress"]
    assert main(["run", *common, "--evaluations", "200", "--checkpoint-every", "1",
                 "--out", str(out)]) == 0
    assert main(["resume", str(out), "--evaluations", "400", "--no-progress",
                 "--scheduler", client.scheduler.address]) == 0
    whole = qdmod.Optimizer("map-elites", qdmod.tasks.Arm(dof=4), seed=2,
                            strategy_params={"init_size": 100}, lineage=False).run(400)
    assert pd.read_csv(out / "metrics.csv")["qd_score"].tolist() == pytest.approx(
        whole.metrics["qd_score"].tolist(), rel=0, abs=1e-9)
