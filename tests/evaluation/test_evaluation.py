"""The evaluation layer: in-process, process pool, any Executor (threads, Dask)."""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.evaluation import Evaluator, evaluate_safely

from helpers import FlakySphere, ProcessCountingSphere


def run(task: qdmod.Task, **kwargs) -> qdmod.Result:
    with qdmod.Optimizer(
        "map-elites", task, seed=11, strategy_params={"init_size": 120, "batch_size": 60},
        **kwargs,
    ) as opt:
        return opt.run(600)


def comparable(result: qdmod.Result) -> pd.DataFrame:
    return result.metrics.drop(columns="elapsed_s")


def test_process_pool_and_executors_give_the_in_process_result() -> None:
    task = FlakySphere(dim=6)
    reference = comparable(run(task))
    assert reference["batch_failed"].sum() > 0
    pd.testing.assert_frame_equal(reference, comparable(run(task, workers=2)))
    with ThreadPoolExecutor(max_workers=3) as pool:
        pd.testing.assert_frame_equal(reference, comparable(run(task, executor=pool)))


def test_pool_workers_keep_their_task_state_across_batches() -> None:
    task = ProcessCountingSphere(dim=4)
    with Evaluator(task, workers=2, chunks_per_worker=1) as evaluator:
        assert evaluator.backend == "process-pool"
        notes = [evaluator.evaluate(np.zeros((8, 4))).errors for _ in range(5)]
    calls: dict[str, int] = {}
    for note in np.concatenate(notes):
        pid, count = note.split(":")
        calls[pid] = max(calls.get(pid, 0), int(count))
    assert len(calls) <= 2
    # 10 chunks went to at most 2 processes, each using one long-lived copy of the task.
    assert sum(calls.values()) == 10


def test_order_is_preserved_across_chunks() -> None:
    task = qdmod.tasks.Sphere(dim=4)
    genomes = np.random.default_rng(0).normal(size=(37, 4))
    with ThreadPoolExecutor(4) as pool:
        out = Evaluator(task, workers=4, executor=pool).evaluate(genomes)
    assert np.array_equal(out.fitness, task.evaluate(genomes).fitness)


def test_a_raising_batch_is_split_to_isolate_the_broken_genomes() -> None:
    task = FlakySphere(dim=4)
    genomes = np.zeros((5, 4))
    genomes[2, 0] = 1.0  # raises
    genomes[4, 1] = 1.0  # NaN
    out = evaluate_safely(task, genomes)
    assert out.status.tolist() == ["ok", "ok", "failed", "ok", "failed"]
    assert out.errors[2].startswith("RuntimeError: simulated crash")
    assert "fitness is nan" in out.errors[4]
    assert np.isfinite(out.fitness[[0, 1, 3]]).all()


def test_a_task_with_wrong_output_shapes_is_reported_per_genome() -> None:
    class Broken(qdmod.tasks.Sphere):
        def evaluate(self, genomes):
            return qdmod.Evaluations(np.zeros(len(genomes) + 1), np.zeros((1, 2)))

    out = evaluate_safely(Broken(dim=4), np.zeros((3, 4)))
    assert (out.status == "failed").all()
    assert "fitness values for 1 genomes" in out.errors[0]


def test_a_genome_that_kills_its_worker_is_recorded_failed_and_the_pool_recovers() -> None:
    import os

    from helpers import WorkerKillingSphere

    task = WorkerKillingSphere(dim=4, main_pid=os.getpid())
    genomes = np.zeros((12, 4))
    genomes[[3, 8], 0] = 2.0  # these two kill whichever worker evaluates them
    with Evaluator(task, workers=2, chunks_per_worker=2) as evaluator:
        out = evaluator.evaluate(genomes)
        assert out.status.tolist() == ["failed" if i in (3, 8) else "ok" for i in range(12)]
        assert "worker process died" in out.errors[3]
        assert np.array_equal(out.fitness[out.status == "ok"],
                              task.evaluate(genomes[out.status == "ok"]).fitness)
        again = evaluator.evaluate(np.zeros((4, 4)))  # the pool works after recovering
        assert (again.status == "ok").all()


def test_an_executor_that_is_neither_an_executor_nor_a_client_is_named() -> None:
    with pytest.raises(TypeError, match=r"executor must be a concurrent\.futures\.Executor"):
        Evaluator(qdmod.tasks.Sphere(dim=2), executor="tcp://127.0.0.1:8786")


def test_workers_dying_at_start_up_are_a_clear_error_not_failed_genomes(
        tmp_path: Path) -> None:
    """A script without a __main__ guard: its spawned workers cannot start."""
    script = tmp_path / "unguarded.py"
    script.write_text(
        "import qdmod\n"
        "opt = qdmod.Optimizer('map-elites', qdmod.tasks.Sphere(dim=3), seed=0, workers=2,\n"
        "                      lineage=False, strategy_params={'init_size': 8,\n"
        "                                                      'batch_size': 8})\n"
        "opt.run(16)\n"
    )
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert done.returncode != 0
    assert 'if __name__ == "__main__":' in done.stderr
    assert "die as they start" in done.stderr
