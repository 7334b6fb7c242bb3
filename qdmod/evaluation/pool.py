"""Local worker pools whose workers die with the process that made them.

:func:`new_pool` makes a ``ProcessPoolExecutor`` of spawned processes, as
``multiprocessing``'s ``spawn`` start method does, except for the first thing each
worker runs: :func:`qdmod.evaluation.worker_start.main`, loaded by its file path, which
installs the parent-death guard before the worker imports anything (its main module,
qdmod, NumPy, PyBullet; seconds, many under load), then starts the worker as
``multiprocessing`` would. A worker whose parent is SIGKILLed while it starts up exits
at once instead of when its imports are done.

Only the command line of a spawned worker differs from ``multiprocessing``'s (its own
``_launch`` runs, with ``spawn.get_command_line`` wrapped); the pickled process, its
pipes and the resource tracker are ``multiprocessing``'s own. Where
the command line cannot be changed (not POSIX, a frozen executable), the pool is a
plain spawned one whose initializer installs the guard, after the imports.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import os
import sys
import threading
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import spawn
from pathlib import Path
from typing import Any

from qdmod.evaluation.worker_start import die_with_parent

__all__ = ["WORKER_START", "guarded_start", "new_pool", "worker_context",
           "worker_start_program"]

#: Held while a guarded worker is launched (``spawn.get_command_line`` is swapped).
_GUARD_LOCK = threading.Lock()
#: The file every pool worker runs first (loaded by path: no package import before it).
WORKER_START = Path(__file__).resolve().with_name("worker_start.py")


def worker_start_program(parent: int, **spawn_arguments: int | None) -> str:
    """The ``python -c`` program a pool worker starts with.

    It loads :data:`WORKER_START` by its path (so that nothing of qdmod is imported
    before it) and calls its ``main(parent, **spawn_arguments)``.

    Parameters
    ----------
    parent : int
        The process id of the pool's owner, which the worker dies with.
    **spawn_arguments
        ``multiprocessing.spawn.spawn_main``'s arguments (``tracker_fd``,
        ``pipe_handle``).
    """
    arguments = "".join(f", {name}={value!r}" for name, value in spawn_arguments.items())
    return "\n".join([
        f"path = {str(WORKER_START)!r}",
        "start = {'__name__': '__qdmod_worker_start__', '__file__': path}",
        "with open(path, 'rb') as source:",
        "    exec(compile(source.read(), path, 'exec'), start)",
        f"start['main']({int(parent)}{arguments})",
    ])


def _guarded(cmd: list[str], parent: int, **spawn_arguments: int | None) -> list[str]:
    """``multiprocessing``'s worker command line with :func:`worker_start_program`."""
    if "-c" not in cmd[:-1]:  # a frozen executable: no program to replace
        return cmd
    at = cmd.index("-c") + 1
    return [*cmd[:at], worker_start_program(parent, **spawn_arguments), *cmd[at + 1:]]


if os.name == "posix":
    from multiprocessing import popen_spawn_posix

    class _GuardedPopen(popen_spawn_posix.Popen):
        """``multiprocessing``'s spawning ``Popen``, with the guarded command line.

        Its ``_launch`` is the standard library's own; while it runs,
        ``multiprocessing.spawn.get_command_line`` (which it calls for the worker's
        command line) returns the line with :func:`worker_start_program`. A process
        another thread spawns meanwhile gets the guard too, which only makes it die
        with its parent as well.
        """

        def _launch(self, process_obj: Any) -> None:
            with _GUARD_LOCK:
                original = spawn.get_command_line

                def guarded(**spawn_arguments: Any) -> list[str]:
                    return _guarded(original(**spawn_arguments), os.getpid(),
                                    **spawn_arguments)

                spawn.get_command_line = guarded
                try:
                    super()._launch(process_obj)  # type: ignore[misc]
                finally:
                    spawn.get_command_line = original

    class _GuardedProcess(multiprocessing.context.SpawnProcess):
        """A spawned process started by :class:`_GuardedPopen`."""

        @staticmethod
        def _Popen(process_obj: Any) -> Any:
            return _GuardedPopen(process_obj)

    class _GuardedContext(multiprocessing.context.SpawnContext):
        """The ``spawn`` context, whose processes start with the parent-death guard."""

        Process = _GuardedProcess


def guarded_start() -> bool:
    """Whether pool workers install the parent-death guard before their imports.

    True on POSIX (not for a frozen executable, whose workers run no ``-c`` program).
    """
    return os.name == "posix" and not getattr(sys, "frozen", False)


def worker_context() -> multiprocessing.context.BaseContext:
    """The ``multiprocessing`` context of :func:`new_pool`'s workers.

    With :func:`guarded_start`, ``spawn`` whose workers install the parent-death guard
    first (:mod:`qdmod.evaluation.worker_start`); else plain ``spawn``.
    """
    if guarded_start():
        return _GuardedContext()
    return multiprocessing.get_context("spawn")


def new_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes that die with this process.

    Each worker dies with this process, even SIGKILLed, even while the worker starts up
    (:mod:`qdmod.evaluation.worker_start`). The pool's workers must be started from a
    thread that outlives them (on Linux a worker is killed when the thread that started
    it ends); the Optimizer starts them from the thread that evaluates.

    Parameters
    ----------
    workers : int
        The number of worker processes.
    """
    if guarded_start():
        return ProcessPoolExecutor(max_workers=workers, mp_context=worker_context())
    # No guarded start: the guard in the initializer, after the worker's imports.
    return ProcessPoolExecutor(max_workers=workers, mp_context=worker_context(),
                               initializer=die_with_parent, initargs=(os.getpid(),))
