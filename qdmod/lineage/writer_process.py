"""The lineage writer process: the batches of a cheap task written on another core.

On a task as cheap as the 100-D sphere (a batch of 540 in about 1.5 ms) the rows of a
batch cost SQLite about as long as the batch itself, and a thread cannot take that off
the optimiser: the thread needs the GIL between every two rows. :class:`ProcessWriter`
starts ``qdmod/lineage/_write_batches.py`` as a child process with a connection of its
own and sends it each batch's columns as they are
(:func:`~qdmod.lineage.batch_rows.batch_columns`: a pickle the parent made and a pipe,
about 40 microseconds a sphere batch); the child orders, normalises and plans them.

The child lives in a session of its own (Ctrl-C is the parent's to handle), ends when
its standard input closes, and writes nothing more once its parent is gone. POSIX only;
:class:`~qdmod.lineage.LineageStore` keeps its thread elsewhere.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import subprocess
import sys
from pathlib import Path
from typing import Any

from qdmod.lineage._write_batches import framed, packed, unpacked

try:
    import fcntl
except ImportError:  # not POSIX: the store keeps its thread
    fcntl = None  # type: ignore[assignment]

#: The child's script.
CHILD = Path(__file__).with_name("_write_batches.py")


#: Bytes the pipe to the child holds (Linux; 1 MiB is the default most a user may set):
#: about 30 sphere batches, so the optimiser does not wait on a child that lags a little
#: (or is still starting).
PIPE_BYTES = 1 << 20


def _widen(stream: Any) -> None:
    """Makes the pipe behind ``stream`` hold :data:`PIPE_BYTES` where Linux allows it."""
    set_size = getattr(fcntl, "F_SETPIPE_SZ", None) if fcntl is not None else None
    if stream is None or set_size is None:
        return
    with contextlib.suppress(OSError):
        fcntl.fcntl(stream.fileno(), set_size, PIPE_BYTES)


class _WriterProcessError(RuntimeError):
    """The writer process failed: a batch could not be written, or the process died.

    The store turns it into a :class:`~qdmod.lineage.LineageError`.
    """


class _WriterNotStarted(_WriterProcessError):
    """The writer process ended before it was ready, so it wrote no batch.

    Its message says how ("ended as it started (exit code 1)"); the store warns and
    writes the batches on its thread.
    """


class ProcessWriter:
    """Sends batches to a child process that writes them, in order.

    Parameters
    ----------
    path : Path
        The lineage store (its tables exist).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._error: str | None = None
        self._reported = False
        self._unconfirmed: list[bytes] = []  # sent before the child said it was ready
        self._ready = False  # the child said it has its connection
        self._process: subprocess.Popen[bytes] | None = subprocess.Popen(
            [sys.executable, str(CHILD), str(path), str(os.getpid())], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, start_new_session=True,
            env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
        _widen(self._process.stdin)

    def _started(self, wait: bool) -> bool:
        """Whether the child has started and opened the store (``wait``: once it has).

        Raises
        ------
        _WriterNotStarted
            If it ended first: then it wrote no batch (:meth:`unsent` has them).
        """
        process = self._process
        if self._ready or process is None or process.stdout is None:
            return self._ready
        if not wait and not select.select([process.stdout], [], [], 0)[0]:
            return False
        try:
            said = pickle.load(process.stdout)
        except (EOFError, pickle.UnpicklingError, OSError):
            said = None
        if said != ("ready",):
            self._process = None
            self._end(process)
            self._reported = True  # the store is told here, and writes the batches itself
            raise _WriterNotStarted(f"ended as it started (exit code {process.returncode})")
        self._ready = True
        self._unconfirmed = []
        return True

    def unsent(self) -> list[dict[str, Any]]:
        """The batches sent to a child that ended as it started, taken back (columns)."""
        sent, self._unconfirmed = self._unconfirmed, []
        return [unpacked(pickle.loads(message)[1]) for message in sent]  # made here

    @staticmethod
    def available() -> bool:
        """Whether this platform can run the writer process (POSIX sessions)."""
        return os.name == "posix"

    def submit(self, columns: dict[str, Any]) -> None:
        """Sends one batch's columns; raises if an earlier one failed.

        ``columns``: :func:`~qdmod.lineage.batch_rows.batch_columns`.

        Each batch goes down the pipe at once, so a running run's store lags it by
        what the child has not written yet; while the child starts (about 0.06 s) they
        wait in the pipe, and a copy is kept until it says it is ready.

        Raises
        ------
        _WriterNotStarted
            If the child ended as it started (:meth:`unsent` has the batches).
        """
        self._raise_failure()
        message = pickle.dumps(("batch", packed(columns)), protocol=pickle.HIGHEST_PROTOCOL)
        if not self._ready:
            self._unconfirmed.append(message)
            self._started(wait=False)  # forgets the copies once it is ready
        self._write(message)

    def flush(self) -> None:
        """Waits until every sent batch is written; raises if one failed."""
        self._raise_failure()
        if self._process is not None:
            self._send(("flush",))
            self._receive()
        self._raise_failure()

    def close(self) -> None:
        """Waits for every sent batch, then ends the process.

        Raises a failure unless an earlier call raised it already.
        """
        process, self._process = self._process, None
        if process is None:
            return
        try:
            if self._error is None:
                self._process = process
                self._send(("close",))
                self._receive()
                self._process = None
        finally:
            self._end(process)
        if not self._reported:
            self._raise_failure()

    def stop(self) -> None:
        """:meth:`close` that raises nothing (a store collected or the interpreter exiting)."""
        with contextlib.suppress(Exception):
            self.close()

    def _send(self, message: tuple[Any, ...]) -> None:
        """Sends ``message`` (after the batches before it)."""
        self._write(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))

    def _write(self, data: bytes) -> None:
        assert self._process is not None and self._process.stdin is not None
        try:
            self._process.stdin.write(framed(data))
            self._process.stdin.flush()
        except (BrokenPipeError, OSError):
            self._started(wait=True)  # raises if it ended before it was ready
            self._died()

    def _receive(self) -> None:
        """Reads the child's answer to a flush or close (its "ready" first, if unread)."""
        if self._process is None or self._process.stdout is None:  # died while sending
            return
        self._started(wait=True)
        try:
            reply = pickle.load(self._process.stdout)
        except (EOFError, pickle.UnpicklingError, OSError):
            self._died()
            return
        if reply[0] == "error" and self._error is None:
            self._error = str(reply[1])

    def _died(self) -> None:
        process = self._process
        code = None if process is None else process.poll()
        if self._error is None:
            self._error = (f"the lineage writer process of {self.path} ended "
                           f"(exit code {code}); the batches it did not write are not in "
                           "the store, the ones before are intact")
        if process is not None:
            self._end(process)
        self._process = None

    @staticmethod
    def _end(process: subprocess.Popen[bytes]) -> None:
        for stream in (process.stdin, process.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()

    def _raise_failure(self) -> None:
        if self._error is not None:
            self._reported = True
            raise _WriterProcessError(self._error)
