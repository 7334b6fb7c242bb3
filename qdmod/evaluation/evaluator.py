"""The one evaluation layer every strategy goes through.

Backends:

* in-process (``workers=1``, the default);
* a local process pool (``workers=N``), each worker keeping its task, and so any
  expensive state the task builds lazily (a simulator, a terrain), across batches;
* any ``concurrent.futures.Executor``, or a ``dask.distributed.Client`` (its
  ``get_executor()`` is used).

Each batch is cut into many small chunks (``chunks_per_worker`` per worker), so that
workers pull work as they free up: robot evaluations vary about tenfold in cost, and a
few large fixed chunks leave one worker idle at the end of every batch.

Batches are order-preserving: row ``i`` of the result belongs to genome ``i``.
"""

from __future__ import annotations

import itertools
import multiprocessing
import uuid
from collections import OrderedDict
from concurrent.futures import BrokenExecutor, Executor, Future, ProcessPoolExecutor

import numpy as np

from qdmod.checks import check_int
from qdmod.evaluation.safe import evaluate_safely
from qdmod.evaluation.validate import failed_evaluations
from qdmod.task import Evaluations, Task

# Tasks as first received by this worker process, by token (one per Evaluator): later
# chunks reuse the cached object so that the state it built lazily (a simulator, a
# terrain) survives between batches. A worker shared by many runs in turn (a benchmark
# suite on one pool or cluster) keeps only the most recent few, closing the others.
_WORKER_TASKS: OrderedDict[str, Task] = OrderedDict()
_WORKER_TASKS_KEPT = 4


def evaluate_chunk(token: str, task: Task, genomes: np.ndarray) -> Evaluations:
    """Worker-side entry point: evaluates ``genomes`` with this process's copy of the task."""
    cached = _WORKER_TASKS.setdefault(token, task)
    _WORKER_TASKS.move_to_end(token)
    while len(_WORKER_TASKS) > _WORKER_TASKS_KEPT:
        _, evicted = _WORKER_TASKS.popitem(last=False)
        close = getattr(evicted, "close", None)
        if callable(close):
            close()
    return evaluate_safely(cached, genomes)


def _concat(parts: list[Evaluations]) -> Evaluations:
    return Evaluations(
        fitness=np.concatenate([p.fitness for p in parts]),
        descriptors=np.concatenate([p.descriptors for p in parts]),
        status=np.concatenate([p.status for p in parts]),
        errors=np.concatenate([p.errors for p in parts]),
    )


def _alive() -> bool:
    """A no-op task: a worker that can run it started up fine."""
    return True


class Evaluator:
    """Evaluates batches of genomes for a task, in-process or on an executor.

    Parameters
    ----------
    task : Task
        The task to evaluate.
    workers : int
        1 evaluates in this process; N > 1 starts a local pool of N processes (unless
        ``executor`` is given).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Any executor, or a Dask client; takes precedence over ``workers``. It is not
        shut down by :meth:`close`.
    chunks_per_worker : int
        Each batch is cut into about ``n * chunks_per_worker`` chunks, ``n`` being the
        executor's worker count (a Dask cluster's total threads, asked at every batch
        as workers come and go) or ``workers``.
    """

    def __init__(
        self,
        task: Task,
        workers: int = 1,
        executor: Executor | None = None,
        chunks_per_worker: int = 16,
    ) -> None:
        self.workers = check_int("workers", workers, 1)
        self.chunks_per_worker = check_int("chunks_per_worker", chunks_per_worker, 1)
        self.task = task
        self._token = uuid.uuid4().hex
        self._owned: Executor | None = None
        if executor is not None and not isinstance(executor, Executor):
            if not callable(getattr(executor, "get_executor", None)):
                raise TypeError(
                    "executor must be a concurrent.futures.Executor or a "
                    f"dask.distributed.Client, got {type(executor).__name__}")
            executor = executor.get_executor()
        self._executor = executor
        if executor is None and self.workers > 1:
            self._owned = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context("spawn")
            )
            self._executor = self._owned

    @property
    def backend(self) -> str:
        """"in-process", "process-pool" or "executor"."""
        if self._executor is None:
            return "in-process"
        return "process-pool" if self._owned is not None else "executor"

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Evaluates a batch, in order; failed genomes come back as failed rows."""
        if self._executor is None:
            return evaluate_safely(self.task, genomes)
        n_chunks = max(1, min(len(genomes), self._worker_count() * self.chunks_per_worker))
        bounds = np.linspace(0, len(genomes), n_chunks + 1).astype(int)
        chunks = [(a, b) for a, b in itertools.pairwise(bounds) if b > a]
        futures = [self._submit(genomes[a:b]) for a, b in chunks]
        parts = []
        for (a, b), future in zip(chunks, futures, strict=True):
            try:
                parts.append(future.result())
            except Exception:
                # Not a genome's error (evaluate_safely records those): the worker died
                # or the backend failed. Find the genomes responsible one at a time.
                parts.append(self._isolate(genomes[a:b]))
        return _concat(parts)

    def _worker_count(self) -> int:
        """How many workers the executor has (at least ``workers``)."""
        count = self.workers
        client = getattr(self._executor, "_client", None)  # dask's ClientExecutor
        if client is not None:
            try:
                count = max(count, sum(client.nthreads().values()))
            except Exception:  # a scheduler that cannot answer: keep the hint
                pass
        max_workers = getattr(self._executor, "_max_workers", None)  # stdlib pools
        if isinstance(max_workers, int):
            count = max(count, max_workers)
        return count

    def _submit(self, genomes: np.ndarray) -> Future:
        assert self._executor is not None
        try:
            return self._executor.submit(evaluate_chunk, self._token, self.task, genomes)
        except BrokenExecutor:
            self._restart_pool()
            return self._executor.submit(evaluate_chunk, self._token, self.task, genomes)

    def _restart_pool(self) -> None:
        """Replaces a process pool broken by a dying worker (user executors are kept)."""
        if self._owned is not None:
            self._owned.shutdown(wait=False, cancel_futures=True)
            self._owned = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context("spawn")
            )
            self._executor = self._owned

    def _isolate(self, genomes: np.ndarray) -> Evaluations:
        """Evaluates each genome alone; one that kills its worker is recorded failed."""
        d = self.task.descriptor_space.dim
        parts = []
        for i in range(len(genomes)):
            try:
                parts.append(self._submit(genomes[i : i + 1]).result())
            except Exception as exc:
                if isinstance(exc, BrokenExecutor):
                    self._restart_pool()
                    self._check_workers_start()
                parts.append(failed_evaluations(
                    1, d, f"the evaluation's worker process died or failed: "
                          f"{type(exc).__name__}: {exc}"))
        return _concat(parts)

    def _check_workers_start(self) -> None:
        """Raises if a fresh pool's workers die before running anything.

        Then no genome is to blame, and recording every genome as failed would only hide
        the cause.
        """
        if self._owned is None:
            return
        try:
            self._owned.submit(_alive).result()
        except BrokenExecutor:
            self.close()
            raise RuntimeError(
                "the local worker processes die as they start, before evaluating "
                "anything. A script that starts workers (workers > 1) must run its code "
                "under `if __name__ == \"__main__\":`, because each spawned worker "
                "imports the script; the task must also be importable by the workers"
            ) from None
        except Exception:
            return

    def close(self) -> None:
        """Shuts down the pool this evaluator started (not a user-supplied executor)."""
        if self._owned is not None:
            self._owned.shutdown(wait=True, cancel_futures=True)
            self._owned = None
            self._executor = None

    def __enter__(self) -> Evaluator:
        """The evaluator, closed on leaving a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Closes the evaluator (:meth:`close`) on leaving a ``with`` block."""
        self.close()
