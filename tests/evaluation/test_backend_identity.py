"""Every backend gives the in-process run, bit for bit, for every strategy.

A seeded run evaluated in this process, in local processes and on a real Dask cluster
of 2 worker processes on 127.0.0.1 ends with the same archive, population and metrics:
on a sphere whose evaluation fails for some genomes (raises or returns NaN) and on a
cheap robot task (object genomes, a simulator built lazily per worker).

The local processes are one spawned pool of 2 shared by the module's runs (a pool's
start-up, importing qdmod in every worker, takes seconds), and, once, the Optimizer's
own pool (``workers=2``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.evaluation.pool import new_pool

from helpers import FlakySphere

distributed = pytest.importorskip("distributed")

STRATEGIES = ("map-elites", "ga", "nsga2")


def _sphere() -> qdmod.Task:
    return FlakySphere(dim=6)


def _robot() -> qdmod.Task:
    return qdmod.robots.Locomotion(sim_seconds=0.25, warmup_seconds=0.05)


#: name -> (task factory, evaluations, strategy parameters)
TASKS: dict[str, tuple[Callable[[], qdmod.Task], int, dict[str, int]]] = {
    "sphere": (_sphere, 360, {"init_size": 60, "batch_size": 60}),
    "robot": (_robot, 36, {"init_size": 12, "batch_size": 12}),
}


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    """A Dask client of a real LocalCluster: a scheduler and 2 worker processes."""
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                 host="127.0.0.1", dashboard_address=None) as cluster,
        distributed.Client(cluster) as dask_client,
    ):
        yield dask_client


@pytest.fixture(scope="module")
def pool() -> Iterator[ProcessPoolExecutor]:
    """A pool of 2 spawned processes, as the Optimizer's own (``workers=2``) is made."""
    with new_pool(2) as processes:
        yield processes


def _run(strategy: str, task_name: str, **backend: Any) -> qdmod.Result:
    make, evaluations, params = TASKS[task_name]
    with qdmod.Optimizer(strategy, make(), seed=5, lineage=False,
                         strategy_params=dict(params), **backend) as opt:
        return opt.run(evaluations)


def _assert_same(result: qdmod.Result, reference: qdmod.Result) -> None:
    """The same archive (every field of every elite), population and metrics."""
    got, want = result.archive.data(), reference.archive.data()
    assert sorted(got) == sorted(want)
    order_got, order_want = np.argsort(got["index"]), np.argsort(want["index"])
    for name in want:
        a, b = np.asarray(got[name])[order_got], np.asarray(want[name])[order_want]
        if b.dtype == object:
            assert [repr(v) for v in a] == [repr(v) for v in b], name
        else:
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
    assert result.archive.stats == reference.archive.stats
    population = result.population.drop(columns="genome")
    pd.testing.assert_frame_equal(population, reference.population.drop(columns="genome"),
                                  check_exact=True)
    assert [repr(g) for g in result.population["genome"]] == \
        [repr(g) for g in reference.population["genome"]]
    pd.testing.assert_frame_equal(result.metrics.drop(columns="elapsed_s"),
                                  reference.metrics.drop(columns="elapsed_s"),
                                  check_exact=True)


@pytest.mark.parametrize("task_name", list(TASKS))
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_processes_and_dask_give_the_in_process_archive(
        strategy: str, task_name: str, pool: ProcessPoolExecutor, client: Any) -> None:
    reference = _run(strategy, task_name)
    if task_name == "sphere":  # the failure paths are part of what must not differ
        assert reference.metrics["batch_failed"].sum() > 0
    _assert_same(_run(strategy, task_name, executor=pool), reference)
    _assert_same(_run(strategy, task_name, executor=client), reference)
    if (strategy, task_name) == ("map-elites", "robot"):
        _assert_same(_run(strategy, task_name, workers=2), reference)
