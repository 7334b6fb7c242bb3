"""Atomic checkpoints of a run: everything needed to continue it bit for bit.

A checkpoint (``checkpoint.npz``, version 3) is a :class:`~qdmod.run.state.RunState` as
data only: one NumPy ``.npz`` holding a JSON document and arrays
(:mod:`qdmod.state_encoding`), read with ``allow_pickle=False``, so reading a checkpoint can
never run code, whoever wrote it. It holds the SHA-256 of its document and arrays,
checked on every read: a checkpoint changed after it was written is a corrupt one (the
previous checkpoint is then read instead, with a warning). Checkpoints verify
themselves rather than appear in the run folder's manifest (see :mod:`qdmod.run.manifest`).

It holds the strategy (its registered name, parameters and state: archive, curiosity
scores, population, every random generator: numpy's, the GA's Python ``random``,
pymoo's), the task's config, the Optimizer's counters and metrics, and the state of the
run's lineage recorder and checkpointer.

A third-party strategy or task that cannot be described as data is stored as a pickle
inside it only if its class opts in (``pickled_state = True``); loading such a
checkpoint, and the pickled checkpoints of qdmod before 0.2 (``checkpoint.pkl``,
versions 1 and 2), needs ``trust=True`` (``qdmod resume --trust-checkpoint``).

It is written to a
temporary file in the same directory, flushed with ``fsync`` and renamed over the old
one, so a crash at any moment leaves either the previous or the new checkpoint, never a
broken one. The temporary file of a writer killed mid-write (``.checkpoint-PID-XXXX``) is
removed by the next :func:`write_checkpoint` or :func:`read_checkpoint` in its directory
(:func:`remove_stale_temporaries`).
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
from qdmod.errors import CheckpointError, UntrustedCheckpointError
from qdmod.state_encoding import (
    StateError,
    UntrustedStateError,
    read_state_file,
    write_state_file,
)

#: File name of a run's checkpoint inside its run directory.
CHECKPOINT_NAME = "checkpoint.npz"
#: The checkpoint before the latest, kept so a damaged latest one costs K batches only.
PREVIOUS_NAME = "checkpoint.previous.npz"
#: File name of the pickled checkpoints of qdmod before 0.2 (versions 1 and 2).
LEGACY_NAME = "checkpoint.pkl"
#: The previous checkpoint beside :data:`LEGACY_NAME`.
LEGACY_PREVIOUS_NAME = "checkpoint.previous.pkl"
FORMAT = "qdmod.checkpoint"
#: The version written: 3 is data only (JSON and arrays); 2 and 1 were pickles of a
#: :class:`~qdmod.run.state.RunState` and of the layout before it.
VERSION = 3
#: The versions this qdmod reads (1 and 2 only when trusted).
READABLE_VERSIONS = (1, 2, 3)
#: The versions that are pickles.
PICKLED_VERSIONS = (1, 2)


#: Prefix of the temporary file a checkpoint is written to before its rename.
TEMPORARY_PREFIX = ".checkpoint-"
#: A temporary file's name: the prefix, the writer's process id (since this version),
#: then random characters.
_TEMPORARY = re.compile(re.escape(TEMPORARY_PREFIX) + r"(?:(\d+)-)?")
#: When this process loaded qdmod's checkpoints (about when it started): a temporary file
#: without a process id and older than this is a leftover.
_LOADED = time.time()


def _previous(path: Path) -> Path:
    if path.name == CHECKPOINT_NAME:
        return path.with_name(PREVIOUS_NAME)
    if path.name == LEGACY_NAME:
        return path.with_name(LEGACY_PREVIOUS_NAME)
    return path.with_name(path.stem + ".previous" + path.suffix)


def checkpoint_path(run_dir: str | Path) -> Path:
    """The checkpoint of the run in ``run_dir``: ``checkpoint.npz``, else a legacy pickle.

    A folder written by qdmod before 0.2 holds ``checkpoint.pkl`` only; that is returned
    when there is no ``checkpoint.npz`` (reading it needs ``trust=True``).
    """
    run_dir = Path(run_dir)
    path = run_dir / CHECKPOINT_NAME
    legacy = run_dir / LEGACY_NAME
    if not path.exists() and not (run_dir / PREVIOUS_NAME).exists() and legacy.exists():
        return legacy
    return path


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
    """Writes ``state`` (a :mod:`qdmod.state_encoding` tree) to ``path`` atomically.

    It goes to a temporary file, is flushed with fsync, then renamed. The checkpoint
    it replaces is kept beside it (:data:`PREVIOUS_NAME`). If writing fails (disk full,
    read-only directory) a :class:`CheckpointError` names the file and the existing
    checkpoints are left as they were; so does a state that holds something other than
    data (:class:`~qdmod.state_encoding.StateError`). Temporary files left by a killed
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
            write_state_file(f, payload)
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
    except StateError as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise CheckpointError(f"could not write checkpoint {path}: {exc}") from None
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
    trust: bool = False,
) -> dict[str, Any]:
    """Reads a checkpoint written by :func:`write_checkpoint`; clear errors otherwise.

    A checkpoint of version 3 is data only and reads as a :mod:`qdmod.state_encoding` tree. A
    pickled one (``checkpoint.pkl`` of qdmod before 0.2) is read only with ``trust``.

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
    trust : bool
        Whether to unpickle a pickled checkpoint. Unpickling can run any code: only for
        checkpoints you wrote.

    Raises
    ------
    UntrustedCheckpointError
        A pickled checkpoint (or one holding a pickled part) without ``trust``.
    CheckpointError
        Naming the file(s) and the problem.
    """
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or os.PathLike, got {path!r}")
    path = Path(path)
    if path.is_dir():
        path = checkpoint_path(path)
    remove_stale_temporaries(path.parent)
    try:
        return _read(path, check, trust)
    except UntrustedCheckpointError:
        raise
    except CheckpointError as latest:
        previous = _previous(path)
        if not fall_back or not previous.exists():
            raise
        try:
            state = _read(previous, check, trust)
        except CheckpointError as older:
            raise CheckpointError(f"{latest}; and {older}") from latest
        warnings.warn(f"{latest}; resuming from the previous checkpoint {previous}",
                      RuntimeWarning, stacklevel=2)
        return state


def _read(path: Path, check: Callable[[dict[str, Any]], None] | None = None,
          trust: bool = False) -> dict[str, Any]:
    if not path.exists():
        raise CheckpointError(f"no checkpoint at {path}")
    state = _load_pickle(path, trust) if _is_pickle(path) else _load_data(path)
    # compared only as plain values: a crafted entry may be an array, whose == is one
    if not isinstance(state, dict) or not isinstance(state.get("format"), str) \
            or state["format"] != FORMAT:
        raise CheckpointError(f"{path} is not a qdmod checkpoint")
    version = state.get("version")
    if not isinstance(version, int) or isinstance(version, bool) \
            or version not in READABLE_VERSIONS:
        raise CheckpointError(f"checkpoint {path} has version {shown(state.get('version'))}, "
                              f"this qdmod reads versions "
                              f"{', '.join(map(str, READABLE_VERSIONS))}")
    if state["version"] in PICKLED_VERSIONS and not _is_pickle(path):
        raise CheckpointError(f"{path} claims version {state['version']}, a pickle, but "
                              "holds data")
    if check is not None:
        try:
            check(state)
        except UntrustedStateError as exc:
            raise UntrustedCheckpointError(f"checkpoint {path}: {exc}") from None
        except (ValueError, TypeError) as exc:
            raise CheckpointError(f"checkpoint {path} is not a usable qdmod checkpoint: "
                                  f"{exc}") from None
    return state


def _is_pickle(path: Path) -> bool:
    """Whether ``path`` starts like a pickle (protocols 2 to 5) rather than a zip."""
    try:
        with open(path, "rb") as f:
            head = f.read(2)
    except OSError:
        return False
    return len(head) == 2 and head[0] == 0x80 and 2 <= head[1] <= 5


def _load_data(path: Path) -> Any:
    try:
        return read_state_file(path)
    except StateError as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: {exc}") from None
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read: {exc.strerror or exc}") \
            from None


def _load_pickle(path: Path, trust: bool) -> Any:
    if not trust:
        raise UntrustedCheckpointError(
            f"checkpoint {path} is a pickle (written by qdmod before 0.2, or holding a "
            "part that opted in to pickled_state), and unpickling can run any code: load "
            "it only if you wrote it, with trust_checkpoint=True "
            "(qdmod resume --trust-checkpoint)")
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except Exception as exc:
        reason = " ".join(str(exc).split())  # one line, whatever pickle said
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: "
                              f"{type(exc).__name__}: {reason}") from exc
