"""Atomic checkpoints of a run: everything needed to continue it bit for bit.

A checkpoint is a pickle (protocol 5) of a :class:`~qdmod.run_state.RunState` as a dict:
the strategy (with its archive, curiosity scores and every random generator: numpy's,
the GA's Python ``random``, pymoo's), the task, the Optimizer's counters and metrics,
and the state of the run's lineage recorder and checkpointer. It is written to a
temporary file in the same directory, flushed with ``fsync`` and renamed over the old
one, so a crash at any moment leaves either the previous or the new checkpoint, never a
broken one. The temporary file of a writer killed mid-write (``.checkpoint-PID-XXXX``) is
removed by the next :func:`write_checkpoint` or :func:`read_checkpoint` in its directory
(:func:`remove_stale_temporaries`).

Checkpoints are pickles: only load those you wrote (as with any pickle).
"""

from __future__ import annotations

import os
import pickle
import re
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from qdmod.checks import shown
from qdmod.errors import QdmodError

#: File name of a run's checkpoint inside its run directory.
CHECKPOINT_NAME = "checkpoint.pkl"
#: The checkpoint before the latest, kept so a damaged latest one costs K batches only.
PREVIOUS_NAME = "checkpoint.previous.pkl"
FORMAT = "qdmod.checkpoint"
#: The version written; 2 holds a :class:`~qdmod.run_state.RunState` (batch counter and
#: callback states), 1 the layout before it.
VERSION = 2
#: The versions this qdmod reads.
READABLE_VERSIONS = (1, 2)


#: Prefix of the temporary file a checkpoint is written to before its rename.
TEMPORARY_PREFIX = ".checkpoint-"
#: A temporary file's name: the prefix, the writer's process id (since this version),
#: then random characters.
_TEMPORARY = re.compile(re.escape(TEMPORARY_PREFIX) + r"(?:(\d+)-)?")
#: When this process loaded qdmod's checkpoints (about when it started): a temporary file
#: without a process id and older than this is a leftover.
_LOADED = time.time()


class CheckpointError(QdmodError, RuntimeError):
    """A checkpoint that is missing, unreadable or not a qdmod checkpoint.

    A :class:`~qdmod.errors.QdmodError` and, as before, a ``RuntimeError``.
    """


def _previous(path: Path) -> Path:
    return path.with_name(PREVIOUS_NAME) if path.name == CHECKPOINT_NAME else \
        path.with_name(path.stem + ".previous" + path.suffix)


def _writer_is_gone(name: str, modified: float) -> bool:
    """Whether the temporary file ``name`` (modified at ``modified``) is a leftover."""
    match = _TEMPORARY.match(name)
    if match is None:
        return False
    if match.group(1) is None:  # written before temporary names held the writer's pid
        return modified < _LOADED
    pid = int(match.group(1))
    if pid == os.getpid():  # this process writes one checkpoint at a time
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # a live process of another user
        return False
    return False


def remove_stale_temporaries(directory: str | Path) -> list[Path]:
    """Removes the checkpoint temporary files of writers killed mid-write.

    A temporary file (``.checkpoint-PID-XXXX``) is stale when the process that wrote it
    (PID, on this host) is no longer alive, or it is this process's own; one named the
    older way (``.checkpoint-XXXX``) when it is older than this process. Called by
    :func:`write_checkpoint` and :func:`read_checkpoint`, so a run or resume cleans up
    after a killed one. Files that cannot be removed are left alone.

    Parameters
    ----------
    directory : str or Path
        The run directory.

    Returns
    -------
    list of Path
        The files removed.
    """
    removed: list[Path] = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(TEMPORARY_PREFIX):
            continue
        try:
            if entry.is_file(follow_symlinks=False) and \
                    _writer_is_gone(entry.name, entry.stat(follow_symlinks=False).st_mtime):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue
    return removed


def write_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Writes ``state`` to ``path`` atomically (temporary file, fsync, rename).

    The checkpoint it replaces is kept beside it (:data:`PREVIOUS_NAME`). If writing
    fails (disk full, read-only directory) a :class:`CheckpointError` names the file
    and the existing checkpoints are left as they were. Temporary files left by a killed
    writer are removed first (:func:`remove_stale_temporaries`).
    """
    path = Path(path)
    payload = {"format": FORMAT, "version": VERSION, **state}
    existed = path.exists()
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path.parent)
        fd, tmp = tempfile.mkstemp(prefix=f"{TEMPORARY_PREFIX}{os.getpid()}-",
                                   dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            pickle.dump(payload, f, protocol=5)
            f.flush()
            os.fsync(f.fileno())
        if path.exists():
            os.replace(path, _previous(path))
        os.replace(tmp, path)
    except OSError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        kept = ("the previous checkpoint is intact" if existed else
                "there is no earlier checkpoint to resume from")
        raise CheckpointError(f"could not write checkpoint {path}: {exc}; {kept}") from exc
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
    return path


def read_checkpoint(
    path: str | Path,
    fall_back: bool = True,
    check: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Reads a checkpoint written by :func:`write_checkpoint`; clear errors otherwise.

    With ``fall_back``, a missing, truncated or corrupt latest checkpoint is reported
    as a warning naming it, and the previous checkpoint is read instead (if it is
    good; otherwise the error names both files). Temporary files left in its directory
    by a killed writer are removed (:func:`remove_stale_temporaries`).

    Parameters
    ----------
    path : str or Path
        The checkpoint file, or the run directory holding :data:`CHECKPOINT_NAME`.
    fall_back : bool
        Read the previous checkpoint when the latest one is bad.
    check : callable, optional
        Called with each state read; it raises ``ValueError`` or ``TypeError`` for one
        whose content is wrong (missing keys, wrong types), which then counts as a
        corrupt checkpoint.

    Raises
    ------
    CheckpointError
        Naming the file(s) and the problem.
    """
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or os.PathLike, got {path!r}")
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    remove_stale_temporaries(path.parent)
    try:
        return _read(path, check)
    except CheckpointError as latest:
        previous = _previous(path)
        if not fall_back or not previous.exists():
            raise
        try:
            state = _read(previous, check)
        except CheckpointError as older:
            raise CheckpointError(f"{latest}; and {older}") from latest
        warnings.warn(f"{latest}; resuming from the previous checkpoint {previous}",
                      RuntimeWarning, stacklevel=2)
        return state


def _read(path: Path, check: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    if not path.exists():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)
    except Exception as exc:
        reason = " ".join(str(exc).split())  # one line, whatever pickle said
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: "
                              f"{type(exc).__name__}: {reason}") from exc
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a qdmod checkpoint")
    if state.get("version") not in READABLE_VERSIONS:
        raise CheckpointError(f"checkpoint {path} has version {shown(state.get('version'))}, "
                              f"this qdmod reads versions "
                              f"{', '.join(map(str, READABLE_VERSIONS))}")
    if check is not None:
        try:
            check(state)
        except (ValueError, TypeError) as exc:
            raise CheckpointError(f"checkpoint {path} is not a usable qdmod checkpoint: "
                                  f"{exc}") from None
    return state
