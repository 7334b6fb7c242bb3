"""The one evaluation layer every strategy goes through.

Backends:

* in-process (``workers=1``, the default);
* a local process pool (``workers=N``), each worker keeping its task, and so any
  expensive state the task builds lazily (a simulator, a terrain), across batches;
* any ``concurrent.futures.Executor``, or a ``dask.distributed.Client`` (its
  ``get_executor()`` is used).

Each batch is cut into many small chunks (``chunks_per_worker`` per worker), so that
workers pull work as they free up: robot evaluations vary about tenfold in cost, and a
few large fixed chunks leave one worker idle at the end of every batch. Chunks are never
cut so small that the backend's per-task cost weighs: each carries at least
:data:`MIN_CHUNK_SECONDS` of evaluation, as measured in the workers on the previous
batch (cheap tasks are cut into fewer, larger chunks; robot batches are not affected).

On Dask chunks are submitted as impure tasks, so the client does not hash every
chunk's genomes and task to name it.

Batches are order-preserving: row ``i`` of the result belongs to genome ``i``.

Waiting for a batch is done in short slices, so that Ctrl-C stops a run at any moment,
and, on Dask, so that a lost scheduler stops the run with a
:class:`~qdmod.errors.ClusterLostError` after ``cluster_timeout`` seconds
(:data:`CLUSTER_TIMEOUT`, or the ``QDMOD_CLUSTER_TIMEOUT`` environment variable) instead
of waiting forever. A local pool's workers exit when the main process dies, even by
SIGKILL, even while they start up (:func:`qdmod.evaluation.pool.new_pool`).
"""

from __future__ import annotations

import itertools
import math
import os
import time
import uuid
from collections import OrderedDict
from concurrent.futures import (
    FIRST_COMPLETED,
    BrokenExecutor,
    Executor,
    Future,
    wait,
)
from typing import Any

import numpy as np

from qdmod.checks import check_int
from qdmod.errors import ClusterLostError, WorkerStartError
from qdmod.evaluation.pool import new_pool
from qdmod.evaluation.safe import evaluate_safely
from qdmod.evaluation.samples import SampleRows, sample_rows
from qdmod.evaluation.validate import failed_evaluations, validate_evaluations
from qdmod.task import Evaluations, Task, concat_evaluations

# Tasks as first received by this worker process, by token (one per Evaluator): later
# chunks reuse the cached object so that the state it built lazily (a simulator, a
# terrain) survives between batches. A worker shared by many runs in turn (a benchmark
# suite on one pool or cluster) keeps only the most recent few, closing the others.
_WORKER_TASKS: OrderedDict[str, Task] = OrderedDict()
_WORKER_TASKS_KEPT = 4


#: Seconds a Dask client may stay disconnected from its scheduler before the run stops
#: with a :class:`~qdmod.errors.ClusterLostError`; the ``QDMOD_CLUSTER_TIMEOUT``
#: environment variable overrides it, and so does ``Evaluator(cluster_timeout=...)``.
CLUSTER_TIMEOUT = 60.0
#: The environment variable that sets the default ``cluster_timeout``.
CLUSTER_TIMEOUT_ENV = "QDMOD_CLUSTER_TIMEOUT"
#: Seconds of each wait for results, between two checks of the cluster (and chances
#: for Ctrl-C).
_WAIT_SLICE = 0.25
#: Seconds of evaluation each chunk carries at least (when the batch has enough): a
#: Dask task costs a few milliseconds, so this keeps it below 1 % of a chunk.
MIN_CHUNK_SECONDS = 0.5


def default_cluster_timeout() -> float:
    """The default ``cluster_timeout``: ``QDMOD_CLUSTER_TIMEOUT`` if set, else 60 s.

    Raises
    ------
    ValueError
        ``QDMOD_CLUSTER_TIMEOUT`` is not a positive number of seconds.
    """
    text = os.environ.get(CLUSTER_TIMEOUT_ENV, "").strip()
    if not text:
        return CLUSTER_TIMEOUT
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{CLUSTER_TIMEOUT_ENV}={text!r} is not a positive number of "
                         "seconds")
    return value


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


def timed_chunk(token: str, task: Task, genomes: np.ndarray) -> tuple[Evaluations, float]:
    """:func:`evaluate_chunk`, and the seconds it took in the worker."""
    start = time.perf_counter()
    out = evaluate_chunk(token, task, genomes)
    return out, time.perf_counter() - start


def chunk_count(n: int, workers: int, chunks_per_worker: int,
                seconds_per_genome: float | None) -> int:
    """How many chunks a batch of ``n`` genomes is cut into.

    ``workers * chunks_per_worker``, but no more than makes chunks of at least
    :data:`MIN_CHUNK_SECONDS` of evaluation at ``seconds_per_genome`` (as measured on the
    previous batch), and no fewer than one per worker; at most one per genome.

    Parameters
    ----------
    n : int
        Genomes in the batch.
    workers : int
        Workers of the backend.
    chunks_per_worker : int
        Chunks per worker wanted, for load balancing.
    seconds_per_genome : float or None
        Measured evaluation seconds per genome in a worker; None: not measured yet.

    Returns
    -------
    int
        Between 1 and ``max(n, 1)``.
    """
    count = workers * chunks_per_worker
    if seconds_per_genome is not None:
        count = min(count, max(workers, int(n * seconds_per_genome / MIN_CHUNK_SECONDS)))
    return max(1, min(n, count))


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
    cluster_timeout : float, optional
        With a Dask client: seconds the client may stay disconnected from its scheduler
        before :meth:`evaluate` raises :class:`~qdmod.errors.ClusterLostError` (the run
        then resumes from its last checkpoint). None: :func:`default_cluster_timeout`,
        60 s unless the ``QDMOD_CLUSTER_TIMEOUT`` environment variable says otherwise.
        A client that closes itself (after failing to reconnect for its own ``timeout``,
        30 s for ``qdmod run --scheduler``) stops the run at once.
    """

    def __init__(
        self,
        task: Task,
        workers: int = 1,
        executor: Executor | None = None,
        chunks_per_worker: int = 16,
        cluster_timeout: float | None = None,
    ) -> None:
        self.workers = check_int("workers", workers, 1)
        self.chunks_per_worker = check_int("chunks_per_worker", chunks_per_worker, 1)
        if cluster_timeout is None:
            cluster_timeout = default_cluster_timeout()
        if isinstance(cluster_timeout, bool) or not isinstance(cluster_timeout, int | float) \
                or not (math.isfinite(cluster_timeout) and cluster_timeout > 0):
            raise ValueError(f"cluster_timeout must be a positive number of seconds, got "
                             f"{cluster_timeout!r}")
        self.cluster_timeout = float(cluster_timeout)
        self._lost_since: float | None = None  # when the Dask client was last seen connected
        self._scheduler_address: str | None = None  # the scheduler's, while it was known
        self.task = task
        self._token = uuid.uuid4().hex
        self._owned: Executor | None = None
        #: Evaluation seconds per genome in the workers, measured on the last batch.
        self._seconds_per_genome: float | None = None
        #: Chunks the last batch was cut into (0 before the first, or in-process).
        self.last_chunks = 0
        #: What workers are sent for a task with samples > 1 (made on first use).
        self._sample_rows: SampleRows | None = None
        if executor is not None and not isinstance(executor, Executor):
            if not callable(getattr(executor, "get_executor", None)):
                raise TypeError(
                    "executor must be a concurrent.futures.Executor or a "
                    f"dask.distributed.Client, got {type(executor).__name__}")
            executor = executor.get_executor()
        self._executor = executor
        if executor is None and self.workers > 1:
            self._owned = new_pool(self.workers)
            self._executor = self._owned

    @property
    def backend(self) -> str:
        """"in-process", "process-pool" or "executor"."""
        if self._executor is None:
            return "in-process"
        return "process-pool" if self._owned is not None else "executor"

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Evaluates a batch, in order; failed genomes come back as failed rows.

        On an executor, a task with ``samples > 1`` has its ``n * samples`` samples
        spread over the workers (:class:`~qdmod.evaluation.samples.SampleRows`) and
        joined here by its ``combine_samples``.
        """
        if self._executor is None:
            return evaluate_safely(self.task, genomes)
        samples = self.task.samples
        if samples == 1:
            return self._evaluate_rows(genomes, self.task, self._token)
        if self._sample_rows is None:
            self._sample_rows = SampleRows(self.task)
        per_sample = self._evaluate_rows(sample_rows(genomes, samples), self._sample_rows,
                                         f"{self._token}/samples")
        return validate_evaluations(self.task.combine_samples(genomes, per_sample),
                                    len(genomes), self.task.descriptor_space.dim)

    def _evaluate_rows(self, genomes: np.ndarray, task: Task, token: str) -> Evaluations:
        """Evaluates ``genomes`` with ``task`` in chunks on the executor, in order."""
        n_chunks = chunk_count(len(genomes), self._worker_count(), self.chunks_per_worker,
                               self._seconds_per_genome)
        bounds = np.linspace(0, len(genomes), n_chunks + 1).astype(int)
        chunks = [(a, b) for a, b in itertools.pairwise(bounds) if b > a]
        self.last_chunks = len(chunks)
        futures = [self._submit(genomes[a:b], task, token) for a, b in chunks]
        self._wait(futures)
        parts = []
        seconds, timed = 0.0, 0
        for (a, b), future in zip(chunks, futures, strict=True):
            try:
                part, took = future.result()
                seconds, timed = seconds + took, timed + b - a
                parts.append(part)
            except Exception:
                self._check_cluster(wait=True)  # a lost cluster is no genome's fault
                # Not a genome's error (evaluate_safely records those): the worker died
                # or the backend failed. Find the genomes responsible one at a time.
                parts.append(self._isolate(genomes[a:b], task, token))
        if timed:
            self._seconds_per_genome = seconds / timed
        return concat_evaluations(parts)

    def _worker_count(self) -> int:
        """How many workers the executor has (at least ``workers``)."""
        count = self.workers
        client = self._dask_client()
        if client is not None and client.status == "running":
            try:
                timeout = min(10.0, self.cluster_timeout)
                count = max(count, sum(client.nthreads(callback_timeout=timeout).values()))
            except Exception:  # a scheduler that cannot answer: keep the hint
                pass
        max_workers = getattr(self._executor, "_max_workers", None)  # stdlib pools
        if isinstance(max_workers, int):
            count = max(count, max_workers)
        return count

    def _dask_client(self) -> Any:
        """The Dask client behind the executor, or None."""
        return getattr(self._executor, "_client", None)  # dask's ClientExecutor

    def _check_cluster(self, wait: bool = False) -> None:
        """Raises :class:`~qdmod.errors.ClusterLostError` if the Dask cluster is lost.

        Lost: the client has closed (it gave up reconnecting), or it has not been
        connected for :attr:`cluster_timeout` seconds. With ``wait``, a client that is
        reconnecting is waited for (in short slices) until it is connected again or
        lost.
        """
        client = self._dask_client()
        if client is None:
            return
        while True:
            status = client.status
            if status == "running":
                self._lost_since = None
                # remembered while connected: a closed client no longer knows it
                self._scheduler_address = getattr(
                    getattr(client, "scheduler", None), "address", None) \
                    or self._scheduler_address
                return
            now = time.monotonic()
            if self._lost_since is None:
                self._lost_since = now
            address = getattr(getattr(client, "scheduler", None), "address", None) \
                or self._scheduler_address or _configured_address(client)
            if status in ("closing", "closed"):
                reason = ("the Dask client is closed (as it does after failing to "
                          "reconnect for its own timeout)")
            elif now - self._lost_since >= self.cluster_timeout:
                reason = (f"no connection for {self.cluster_timeout:g} s (set by "
                          f"cluster_timeout or {CLUSTER_TIMEOUT_ENV})")
            elif wait:
                time.sleep(_WAIT_SLICE)
                continue
            else:
                return
            raise ClusterLostError(
                f"lost the Dask scheduler at {address}: {reason}. The batch being "
                "evaluated is lost, everything checkpointed before it is not: continue "
                "the run from its last checkpoint with `qdmod resume RUN_DIR` (or "
                "Optimizer.resume), on a new cluster with --scheduler or locally")

    def _wait(self, futures: list[Future[tuple[Evaluations, float]]]) -> None:
        """Waits until every future is done, in short slices.

        Between slices Ctrl-C can interrupt, and a lost Dask cluster raises
        :class:`~qdmod.errors.ClusterLostError` (see :meth:`_check_cluster`).
        """
        pending = {f for f in futures if not f.done()}
        while pending:
            _, pending = wait(pending, timeout=_WAIT_SLICE, return_when=FIRST_COMPLETED)
            self._check_cluster()

    def _submit(self, genomes: np.ndarray, task: Task,
                token: str) -> Future[tuple[Evaluations, float]]:
        """Submits one chunk; its future gives ``(Evaluations, seconds)``."""
        assert self._executor is not None
        self._check_cluster(wait=True)
        client = self._dask_client()
        if client is not None:
            # Impure: every chunk is new work, and the client need not hash its genomes.
            executor: Any = self._executor  # dask's ClientExecutor passes pure= on
            future: Future[tuple[Evaluations, float]] = executor.submit(
                timed_chunk, token, task, genomes, pure=False)
            return future
        try:
            return self._executor.submit(timed_chunk, token, task, genomes)
        except BrokenExecutor:
            self._restart_pool()
            return self._executor.submit(timed_chunk, token, task, genomes)

    def _restart_pool(self) -> None:
        """Replaces a process pool broken by a dying worker (user executors are kept)."""
        if self._owned is not None:
            self._owned.shutdown(wait=False, cancel_futures=True)
            self._owned = new_pool(self.workers)
            self._executor = self._owned

    def _isolate(self, genomes: np.ndarray, task: Task, token: str) -> Evaluations:
        """Evaluates each genome alone; one that kills its worker is recorded failed."""
        d = task.descriptor_space.dim
        parts = []
        for i in range(len(genomes)):
            future = self._submit(genomes[i : i + 1], task, token)
            self._wait([future])
            try:
                parts.append(future.result()[0])
            except Exception as exc:
                self._check_cluster(wait=True)
                if isinstance(exc, BrokenExecutor):
                    self._restart_pool()
                    self._check_workers_start()
                parts.append(failed_evaluations(
                    1, d, f"the evaluation's worker process died or failed: "
                          f"{type(exc).__name__}: {exc}"))
        return concat_evaluations(parts)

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
            raise WorkerStartError(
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


def _configured_address(client: Any) -> str:
    """The scheduler address a Dask client was made with, or "its address unknown"."""
    for where in (getattr(client, "_start_arg", None),
                  getattr(getattr(client, "cluster", None), "scheduler_address", None)):
        if isinstance(where, str) and where:
            return where
    return "(its address unknown)"
