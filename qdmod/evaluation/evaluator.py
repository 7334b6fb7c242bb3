"""The one evaluation layer every strategy goes through.

Backends:

* in-process (``workers=1``, the default);
* a local process pool (``workers=N``), each worker keeping its task, and so any
  expensive state the task builds lazily (a simulator, a terrain), across batches;
* any ``concurrent.futures.Executor``, e.g. ``dask.distributed.Client(...).get_executor()``.

Batches are order-preserving: row ``i`` of the result belongs to genome ``i``.
"""

from __future__ import annotations

import itertools
import multiprocessing
import uuid
from concurrent.futures import Executor, ProcessPoolExecutor

import numpy as np

from qdmod.evaluation.safe import evaluate_safely
from qdmod.task import Evaluations, Task

# Tasks as first received by this worker process, by token: later chunks reuse the
# cached object so that the state it built lazily survives between batches.
_WORKER_TASKS: dict[str, Task] = {}


def evaluate_chunk(token: str, task: Task, genomes: np.ndarray) -> Evaluations:
    """Worker-side entry point: evaluates ``genomes`` with this process's copy of the task."""
    cached = _WORKER_TASKS.setdefault(token, task)
    return evaluate_safely(cached, genomes)


def _concat(parts: list[Evaluations]) -> Evaluations:
    return Evaluations(
        fitness=np.concatenate([p.fitness for p in parts]),
        descriptors=np.concatenate([p.descriptors for p in parts]),
        status=np.concatenate([p.status for p in parts]),
        errors=np.concatenate([p.errors for p in parts]),
    )


class Evaluator:
    """Evaluates batches of genomes for a task, in-process or on an executor.

    Parameters
    ----------
    task : Task
        The task to evaluate.
    workers : int
        1 evaluates in this process; N > 1 starts a local pool of N processes (unless
        ``executor`` is given).
    executor : concurrent.futures.Executor, optional
        Any executor (for example a Dask client's ``get_executor()``); takes precedence
        over ``workers``. It is not shut down by :meth:`close`.
    chunks_per_worker : int
        Each batch is cut into about ``workers * chunks_per_worker`` chunks.
    """

    def __init__(
        self,
        task: Task,
        workers: int = 1,
        executor: Executor | None = None,
        chunks_per_worker: int = 4,
    ) -> None:
        if not isinstance(workers, int | np.integer) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if chunks_per_worker < 1:
            raise ValueError(f"chunks_per_worker must be positive, got {chunks_per_worker}")
        self.task = task
        self.workers = int(workers)
        self.chunks_per_worker = int(chunks_per_worker)
        self._token = uuid.uuid4().hex
        self._owned: Executor | None = None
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
        n_chunks = max(1, min(len(genomes), self.workers * self.chunks_per_worker))
        bounds = np.linspace(0, len(genomes), n_chunks + 1).astype(int)
        futures = [
            self._executor.submit(evaluate_chunk, self._token, self.task, genomes[a:b])
            for a, b in itertools.pairwise(bounds)
            if b > a
        ]
        return _concat([f.result() for f in futures])

    def close(self) -> None:
        """Shuts down the pool this evaluator started (not a user-supplied executor)."""
        if self._owned is not None:
            self._owned.shutdown(wait=True, cancel_futures=True)
            self._owned = None
            self._executor = None

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
