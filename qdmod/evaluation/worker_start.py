"""The first code a local pool worker runs: it makes the worker die with its parent.

A spawned worker's start-up takes seconds (many seconds on a loaded machine): it imports
its main module, qdmod, NumPy and, for the robot task, PyBullet. A parent-death guard
installed after those imports (in the pool's initializer) leaves every worker whose
parent is SIGKILLed meanwhile running until they are done. So the pool of
:mod:`qdmod.evaluation.pool` starts its workers with a command line that loads this file
by its path and calls :func:`main` before anything else, and :func:`main` installs the
guard (:func:`die_with_parent`) before it hands over to ``multiprocessing``'s own
start-up.

This module therefore imports only small standard-library modules and nothing of
qdmod: importing it as ``qdmod.evaluation.worker_start`` would import the ``qdmod``
package first, which is what the guard must come before.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

__all__ = ["WATCH_INTERVAL", "die_with_parent", "main"]

#: Linux's ``PR_SET_PDEATHSIG`` (``<sys/prctl.h>``).
_PR_SET_PDEATHSIG = 1
#: Seconds between two checks, by a worker's watchdog thread, that its parent lives.
WATCH_INTERVAL = 0.25


def die_with_parent(parent: int) -> None:
    """Makes this process exit when the process ``parent`` (its parent) dies.

    A SIGKILLed parent runs no clean-up, and its workers (hundreds of MB each with a
    simulator) would live on. On Linux the kernel kills this process when its parent
    dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``). Everywhere, and in case ``prctl``
    fails, a daemon thread checks every :data:`WATCH_INTERVAL` seconds that the parent
    is still this process's parent and exits the process if it is not. A parent that
    died before this call is caught at once: this process has been re-parented, and
    exits here.

    Parameters
    ----------
    parent : int
        The process id of the process that started this one.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the watchdog alone
            pass
    if os.getppid() != parent:  # it died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name="qdmod-watch-parent").start()


def _watch_parent(parent: int) -> None:
    """The watchdog thread of :func:`die_with_parent`."""
    while os.getppid() == parent:
        time.sleep(WATCH_INTERVAL)
    os._exit(1)


def main(parent: int, pipe_handle: int, tracker_fd: int | None = None) -> None:
    """A pool worker's entry point: :func:`die_with_parent`, then ``multiprocessing``'s.

    Parameters
    ----------
    parent : int
        The process id of the process that started this worker (the pool's owner).
    pipe_handle, tracker_fd : int
        What ``multiprocessing.spawn.spawn_main`` is called with: the pipe the worker
        reads its process object from, and the resource tracker's.
    """
    die_with_parent(parent)
    from multiprocessing.spawn import spawn_main

    spawn_main(pipe_handle, tracker_fd=tracker_fd)
