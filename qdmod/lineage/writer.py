"""Writes a lineage store's batches on a thread of their own, in order.

Writing a row costs SQLite about 1.5 microseconds, as long as a cheap task's whole
evaluation: written in the optimiser's thread, the rows of a 100-D sphere run would
add a third to its time. SQLite releases the GIL while it works, so a thread writing
them runs beside the optimiser, on another core where there is one.

A job that fails (a full disk) is kept: it is raised, as it was, by the next
:meth:`BackgroundWriter.submit` or :meth:`BackgroundWriter.flush`, and no later job
runs, so the store holds exactly the batches before the failed one.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

_STOP = object()


class BackgroundWriter:
    """Runs submitted jobs one after the other on a daemon thread.

    Parameters
    ----------
    name : str
        The thread's name (shown by debuggers and ``threading.enumerate()``).
    """

    def __init__(self, name: str) -> None:
        self._name = name
        self._jobs: queue.Queue[object] = queue.Queue()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._reported = False  # whether the error was raised to the caller already

    def submit(self, job: Callable[[], None]) -> None:
        """Queues ``job``; raises the error of an earlier job, if one failed."""
        self._raise_failure()
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._work, name=self._name, daemon=True)
            self._thread.start()
        self._jobs.put(job)

    def flush(self) -> None:
        """Waits until every queued job has run; raises the error of one that failed."""
        if self._thread is not None:
            self._jobs.join()
        self._raise_failure()

    def close(self) -> None:
        """Runs the queued jobs, then stops the thread.

        Raises a failed job's error unless an earlier call raised it already (closing
        after the error stopped the run does not raise it a second time).
        """
        if self._thread is not None and self._thread.is_alive():
            self._jobs.put(_STOP)
            self._thread.join()
        self._thread = None
        if not self._reported:
            self._raise_failure()

    def stop(self) -> None:
        """Stops the thread once the queued jobs have run, waiting for it to finish.

        Does not wait when called on the writer thread itself (the store it writes
        for was collected there) or at interpreter shutdown, and raises nothing: this
        is what a store that was never closed gets when it is collected or the
        interpreter exits.
        """
        thread = self._thread
        if thread is None or not thread.is_alive():
            return
        self._jobs.put(_STOP)
        if thread is not threading.current_thread():
            thread.join(timeout=60)

    def _raise_failure(self) -> None:
        if self._error is not None:
            self._reported = True
            raise self._error

    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            try:
                if job is _STOP:
                    return
                if self._error is None:  # after a failure nothing more is written
                    assert callable(job)
                    job()
            except BaseException as exc:  # kept for the optimiser's thread to raise
                self._error = exc
            finally:
                job = None  # holds no job (nor the store it writes to) while waiting
                self._jobs.task_done()
