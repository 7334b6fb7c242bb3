"""Which writer a lineage store's batches go to: its thread or its process, and driving it.

A :class:`~qdmod.lineage.LineageStore` writes its batches on a thread of its own
(:class:`~qdmod.lineage.writer.BackgroundWriter`) or in a child process
(:class:`~qdmod.lineage.writer_process.ProcessWriter`); :class:`WriterChoice` picks
one for each batch, as the store's ``writer`` argument says: ``"thread"``,
``"process"`` (the thread where processes are not available or cannot start), or
``"auto"``, the thread until batches come faster than one per ``fast_seconds`` over
``fast_batches`` batches in a row, then the process. It starts the writer it needs,
and hands the process's batches to the thread, with a ``RuntimeWarning``, when the
process ends as it starts.
"""

from __future__ import annotations

import time
import warnings
import weakref
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, TypeVar

from qdmod.errors import LineageError, one_line
from qdmod.lineage.writer import BackgroundWriter
from qdmod.lineage.writer_process import ProcessWriter, _WriterNotStarted, _WriterProcessError

#: The store the writers write for.
Owner = TypeVar("Owner")


class WriterChoice(Generic[Owner]):
    """The writer of one store's batches: chosen, started, flushed and closed.

    Parameters
    ----------
    owner : object
        The store, held weakly: a writer started here stops when the store is
        collected (or the interpreter exits), after writing what it was given.
    make_job : callable
        ``make_job(owner, columns)``: the thread's job that writes one batch's columns
        (:func:`~qdmod.lineage.batch_rows.batch_columns`). A plain function, not a
        bound method, so that the choice does not keep its store alive.
    path : Path
        The store's file (for the process, the thread's name and the warnings).
    kind : {"auto", "thread", "process"}
        The store's ``writer`` argument.
    fast_seconds : float
        ``"auto"`` moves to the process once batches come faster than one per this
        many seconds ...
    fast_batches : int
        ... on average over this many batches in a row.

    Attributes
    ----------
    writer : BackgroundWriter or ProcessWriter or None
        The writer started last (None before the first batch and after :meth:`close`).
    kind : str
        ``kind`` as it is now: ``"thread"`` once the process could not start.
    """

    def __init__(self, owner: Owner, make_job: Callable[[Owner, dict[str, Any]],
                                                         Callable[[], None]],
                 path: Path, kind: str, fast_seconds: float, fast_batches: int) -> None:
        self._owner = weakref.ref(owner)
        self._make_job = make_job
        self.path = path
        self.kind = kind
        self.writer: BackgroundWriter | ProcessWriter | None = None
        self._fast_seconds = fast_seconds
        self._fast_batches = fast_batches
        self._arrivals: deque[float] = deque(maxlen=fast_batches + 1)  # "auto": when

    @property
    def in_process(self) -> bool:
        """Whether the batches go to the writer process now (pickled, not copied)."""
        return isinstance(self.writer, ProcessWriter)

    def submit(self, columns: dict[str, Any]) -> None:
        """Queues one batch's columns with the writer for it (started if need be).

        Raises
        ------
        LineageError
            If an earlier batch could not be written.
        """
        writer = self._current()
        if isinstance(writer, ProcessWriter):
            try:
                writer.submit(columns)
            except _WriterNotStarted as exc:
                self._write_on_thread(writer, exc)
            except _WriterProcessError as exc:
                raise LineageError(str(exc)) from None
        else:
            writer.submit(self._job(columns))

    def flush(self) -> None:
        """Waits until every queued batch is written (a LineageError if one was not)."""
        self._finish("flush")

    def close(self) -> None:
        """Writes the queued batches and stops the writer (a LineageError if one failed).

        The writer is forgotten all the same: the next batch starts a new one.
        """
        try:
            self._finish("close")
        finally:
            self.writer = None

    def _job(self, columns: dict[str, Any]) -> Callable[[], None]:
        """The thread's job for one batch (holding the store until it has run)."""
        return self._make_job(self._owner_now(), columns)

    def _finish(self, how: str) -> None:
        """The writer's ``flush`` or ``close``, as a LineageError if it fails.

        A writer process that ended as it started hands its batches to the thread,
        which then does the same.
        """
        writer = self.writer
        if writer is None:
            return
        try:
            getattr(writer, how)()
        except _WriterNotStarted as exc:
            assert isinstance(writer, ProcessWriter)
            self._write_on_thread(writer, exc)
            getattr(self._current(), how)()
        except _WriterProcessError as exc:
            raise LineageError(str(exc)) from None

    def _write_on_thread(self, process: ProcessWriter, why: _WriterNotStarted) -> None:
        """The thread from now on, given the batches ``process`` had not been sent."""
        self.kind = "thread"
        self.writer = None
        self._warn_thread(str(why))
        thread = self._current()
        assert isinstance(thread, BackgroundWriter)
        for columns in process.unsent():
            thread.submit(self._job(columns))

    def _current(self) -> BackgroundWriter | ProcessWriter:
        """The writer for the next batch: started, or moved from thread to process."""
        if self.kind == "process" and not isinstance(self.writer, ProcessWriter):
            self._use(self._start_process())
        elif self.kind == "auto" and not isinstance(self.writer, ProcessWriter):
            self._arrivals.append(time.monotonic())
            if len(self._arrivals) > self._fast_batches and \
                    self._arrivals[-1] - self._arrivals[0] < \
                    self._fast_batches * self._fast_seconds:
                self._use(self._start_process())
        if self.writer is None:
            self.writer = BackgroundWriter(f"qdmod lineage writer {self.path.name}")
            # A store never closed still writes its queued batches when it is
            # collected or the interpreter exits, and stops its thread (or process).
            weakref.finalize(self._owner_now(), self.writer.stop)
        return self.writer

    def _start_process(self) -> ProcessWriter | None:
        """A new writer process (None, and the thread from now on, if it cannot start)."""
        if not ProcessWriter.available():
            self.kind = "thread"
            return None
        try:
            process = ProcessWriter(self.path)
        except OSError as exc:  # no interpreter to start, no processes left ...
            self.kind = "thread"
            self._warn_thread(f"could not start ({one_line(exc)})")
            return None
        weakref.finalize(self._owner_now(), process.stop)
        return process

    def _use(self, process: ProcessWriter | None) -> None:
        """Makes ``process`` the writer, once the thread has written what it was given."""
        if process is not None:
            if self.writer is not None:  # the thread's batches first, then the process
                self.writer.close()
            self.writer = process

    def _owner_now(self) -> Owner:
        """The store (alive: it is what calls)."""
        owner = self._owner()
        assert owner is not None
        return owner

    def _warn_thread(self, what: str) -> None:
        """Warns that the batches go to the thread, since the process failed ``what``."""
        # stacklevel 5 points where 4 did when this was the store's own method: each
        # path to here is one call deeper (through submit, flush or close).
        warnings.warn(f"the lineage writer process of {self.path} {what}; its batches are "
                      "written on a thread", RuntimeWarning, stacklevel=5)
