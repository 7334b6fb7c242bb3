"""Atomic checkpoints of a run: everything needed to continue it bit for bit.

A checkpoint is a pickle (protocol 5) of a dict holding the strategy (with its archive,
curiosity scores and every random generator: numpy's, the GA's Python ``random``,
pymoo's), the task, the Optimizer's counters and metrics, and the number of lineage
batches recorded when it was written. It is written to a temporary file in the same
directory, flushed with ``fsync`` and renamed over the old one, so a crash at any
moment leaves either the previous or the new checkpoint, never a broken one.

Checkpoints are pickles: only load those you wrote (as with any pickle).
"""

from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

#: File name of a run's checkpoint inside its run directory.
CHECKPOINT_NAME = "checkpoint.pkl"
FORMAT = "qdmod.checkpoint"
VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or not a qdmod checkpoint."""


def write_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Writes ``state`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, "version": VERSION, **state}
    fd, tmp = tempfile.mkstemp(prefix=".checkpoint-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            pickle.dump(payload, f, protocol=5)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Reads a checkpoint written by :func:`write_checkpoint`; clear errors otherwise."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.exists():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: "
                              f"{type(exc).__name__}: {exc}") from exc
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a qdmod checkpoint")
    if state.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {path} has version {state.get('version')}, "
                              f"this qdmod reads version {VERSION}")
    return state
