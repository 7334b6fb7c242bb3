"""One writer per run folder: the lock file ``run.lock``.

An :class:`~qdmod.Optimizer` with a ``run_dir`` takes the folder's lock when it is made
or resumed and gives it back when it is closed (or left as a ``with`` block, or garbage
collected, or when the process ends normally). A second writer, in this process or
another, gets a :class:`RunLockedError` naming the holder.

The lock is an OS lock, :func:`fcntl.flock` on the open file ``run.lock``: the kernel
frees it when the holder dies, however it dies (SIGKILL included). The file also holds
the holder's pid, host, start time and command as JSON; they name the holder in the
error, and a file left behind by a dead process on the same host is taken over with a
one-line warning naming the dead pid. A file left by a process on another host whose
lock is free (a network file system that does not share ``flock`` between hosts) is
not taken over: the error says to remove it if that run is dead.

A clean release deletes the file, so a finished run folder holds no ``run.lock``.

Notes
-----
Linux is the target. Other POSIX systems with ``flock`` (macOS, the BSDs) behave the
same. On platforms without :mod:`fcntl` (Windows) the file is written and removed as
usual but not locked, so a second writer is not detected there.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import socket
import sys
import warnings
import weakref
from datetime import datetime
from pathlib import Path
from typing import Any

from qdmod.errors import MissingRunFolderError, RunLockedError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

#: The lock file's name inside a run folder.
LOCK_NAME = "run.lock"


def _holder_record() -> dict[str, Any]:
    """The lock file's record of this process: pid, host, start time and command."""
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": datetime.now().astimezone().isoformat(timespec="seconds"),
        "command": shlex.join(sys.argv),
    }


def _parse_holder(text: str) -> dict[str, Any]:
    """The holder recorded in a lock file's ``text`` ({} if it is not a usable record)."""
    try:
        record = json.loads(text)
    except ValueError:
        return {}
    return record if isinstance(record, dict) else {}


def _read_fd(fd: int) -> str:
    """The whole content of the open file ``fd``, read from its start."""
    chunks = []
    os.lseek(fd, 0, os.SEEK_SET)
    while chunk := os.read(fd, 65536):
        chunks.append(chunk)
    return b"".join(chunks).decode("utf-8", errors="replace")


def _describe(holder: dict[str, Any]) -> str:
    """The holder in words: ``pid 123 on host h since 2025-01-01T10:00:00+00:00 (cmd)``."""
    if not isinstance(holder.get("pid"), int):
        return "another process (the lock file does not say which yet)"
    text = f"pid {holder['pid']}"
    if holder["pid"] == os.getpid() and holder.get("host") == socket.gethostname():
        text += " (this process)"
    if holder.get("host"):
        text += f" on host {holder['host']}"
    if holder.get("started"):
        text += f" since {holder['started']}"
    if holder.get("command"):
        text += f" ({holder['command']})"
    return text


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (a zombie counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except OSError:
        return False
    return True


def _locked_error(run_dir: Path, path: Path, holder: dict[str, Any]) -> RunLockedError:
    """The error for a run folder whose lock ``path`` is held by ``holder``."""
    return RunLockedError(
        f"run folder {run_dir} is in use by {_describe(holder)}: only one run or resume "
        f"may write to it at a time; wait for it to end or stop it (lock file {path})",
        path=path, holder=holder)


def check_unlocked(run_dir: str | Path) -> None:
    """Raises :class:`RunLockedError` if another writer holds ``run_dir``'s lock now.

    Changes nothing in the folder (a missing folder or lock file is unlocked). A quick
    check before work that should not start if the folder is in use; only
    :meth:`RunLock.acquire` makes sure.

    Parameters
    ----------
    run_dir : str or Path
        The run folder.

    Raises
    ------
    RunLockedError
        If the lock is held, naming the holder.
    """
    run_dir = Path(run_dir)
    path = run_dir / LOCK_NAME
    if fcntl is None:  # pragma: no cover - Windows
        return
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return  # no lock file (or none we can open): nobody holds it
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _locked_error(run_dir, path, _parse_holder(_read_fd(fd))) from None
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


#: The locks this process holds, closed in a forked child (so that only the process
#: that took a lock holds it: a child outliving a killed parent must not keep it).
_HELD: weakref.WeakSet[RunLock] = weakref.WeakSet()


class RunLock:
    """The lock of one run folder, held from :meth:`acquire` to :meth:`release`.

    Released also when the object is garbage collected or the interpreter exits
    normally (:func:`weakref.finalize`), and by the kernel when the process dies.

    Parameters
    ----------
    run_dir : Path
        The run folder.
    fd : int
        The open, locked lock file.
    created_dir : bool
        Whether :meth:`acquire` made the folder (then :meth:`release` removes it again
        if it is still empty).

    Attributes
    ----------
    run_dir, path : Path
        The folder and its lock file.
    """

    def __init__(self, run_dir: Path, fd: int, created_dir: bool) -> None:
        self.run_dir = run_dir
        self.path = run_dir / LOCK_NAME
        self._fd = fd
        self._finalizer = weakref.finalize(self, _release, fd, self.path, os.getpid(),
                                           run_dir if created_dir else None)
        _HELD.add(self)

    @classmethod
    def acquire(cls, run_dir: str | Path, *, create: bool = True) -> RunLock:
        """Takes the lock of ``run_dir``, or raises :class:`RunLockedError`.

        Parameters
        ----------
        run_dir : str or Path
            The run folder.
        create : bool
            Make the folder (and its parents) if missing; with False, a missing folder
            is a ``FileNotFoundError``.

        Returns
        -------
        RunLock
            The held lock; its file records this process.

        Raises
        ------
        RunLockedError
            If another writer holds the lock (naming it), or if the lock file was left
            by a process on another host.
        OSError
            If the lock file cannot be made (a read-only folder, say); the message
            names it.
        """
        run_dir = Path(run_dir)
        created_dir = False
        if not run_dir.is_dir():
            if not create:
                raise MissingRunFolderError(f"no run folder {run_dir}")
            run_dir.mkdir(parents=True, exist_ok=True)
            created_dir = True
        path = run_dir / LOCK_NAME
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise OSError(exc.errno, f"cannot make the lock file {path}: "
                                         f"{exc.strerror}") from None
            try:
                if fcntl is not None:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    except BlockingIOError:
                        raise _locked_error(run_dir, path,
                                            _parse_holder(_read_fd(fd))) from None
                # The holder before us may have removed the file between our open and
                # our flock: then we locked a file nobody else will ever look at.
                try:
                    same = os.stat(path).st_ino == os.fstat(fd).st_ino
                except FileNotFoundError:
                    same = False
                if not same:
                    os.close(fd)
                    continue
                _take_over(run_dir, path, _parse_holder(_read_fd(fd)))
                record = json.dumps(_holder_record()) + "\n"
                try:
                    os.ftruncate(fd, 0)
                    os.lseek(fd, 0, os.SEEK_SET)
                    data = record.encode()
                    while data:  # a write cut short by a full disk fails on the next one
                        data = data[os.write(fd, data):]
                    os.fsync(fd)
                except OSError as exc:  # a full disk
                    raise OSError(exc.errno, f"cannot write the lock file {path}: "
                                             f"{exc.strerror}") from None
            except BaseException:
                os.close(fd)
                raise
            return cls(run_dir, fd, created_dir)

    @property
    def held(self) -> bool:
        """Whether this object still holds the lock."""
        return self._finalizer.alive

    def release(self) -> None:
        """Gives the lock back and removes the lock file (again: nothing happens)."""
        self._finalizer()
        _HELD.discard(self)

    def __repr__(self) -> str:
        """The folder and whether the lock is held, as ``RunLock(...)``."""
        return f"RunLock({str(self.run_dir)!r}, held={self.held})"


def _take_over(run_dir: Path, path: Path, previous: dict[str, Any]) -> None:
    """Checks the record ``previous`` of a lock file whose lock we have just taken.

    A record left by a process of this host that is gone (its lock is free) is taken
    over with a warning; one left by a process on another host is a
    :class:`RunLockedError` (its lock may not be visible from here).
    """
    pid, host = previous.get("pid"), previous.get("host")
    if not isinstance(pid, int):
        return  # a new or empty file, or one we cannot read: nothing to take over
    if host not in (None, socket.gethostname()):
        raise RunLockedError(
            f"run folder {run_dir} was locked by {_describe(previous)}, another host, "
            f"whose lock this host cannot see: if that run is no longer running, remove "
            f"{path} and try again", path=path, holder=previous)
    state = "no longer running" if not _pid_alive(pid) else \
        "running but does not hold the lock (a reused pid)"
    warnings.warn(f"{path}: taking over the stale lock of pid {pid} (since "
                  f"{previous.get('started', '?')}), which is {state}",
                  RuntimeWarning, stacklevel=4)


def _release(fd: int, path: Path, pid: int, created_dir: Path | None) -> None:
    """Removes the lock file ``path`` if it is still ours, then closes ``fd`` (unlocking).

    In a forked child (``pid`` is not this process) only closes its copy of ``fd``.
    """
    if os.getpid() == pid:
        with contextlib.suppress(OSError):
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                os.unlink(path)
    with contextlib.suppress(OSError):
        os.close(fd)
    if created_dir is not None and os.getpid() == pid:
        with contextlib.suppress(OSError):
            created_dir.rmdir()  # only if still empty


def _close_in_child() -> None:
    """After a fork, in the child: drops the inherited copies of this process's locks."""
    for lock in list(_HELD):
        lock._finalizer()
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_in_child)


def empty_run_dir(run_dir: str | Path) -> None:
    """Removes everything in ``run_dir`` but its lock file (call it holding the lock).

    Parameters
    ----------
    run_dir : str or Path
        The run folder to empty.
    """
    import shutil

    for entry in Path(run_dir).iterdir():
        if entry.name == LOCK_NAME:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


__all__ = ["LOCK_NAME", "RunLock", "RunLockedError", "check_unlocked", "empty_run_dir"]
