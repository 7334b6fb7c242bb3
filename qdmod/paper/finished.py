"""Finished runs of a suite kept compact, where they can be committed.

A suite's run folders (``OUT/runs/KEY/``) hold checkpoints and a lock while they run and
are too big to commit. Once a run is finished, checked and saved, :func:`pack` writes
everything the report needs (metrics, final population with genomes, the lineage, config
with its physics, the re-evaluation and audit of its best robots) into one compressed
file, ``OUT/finished/KEY.tar.xz``, and nothing else: no checkpoint, no lock. Commit
these files as they appear. On a fresh clone :func:`qdmod.paper.runner.restore_finished`
unpacks them into ``OUT/runs/`` again, so ``qdmod bench paper`` skips every run already
finished and the report is rebuilt from whatever is committed.

The files are deterministic (sorted members, zero times and owners): packing the same
run twice gives the same bytes, so a re-pack never shows up as a change.
"""

from __future__ import annotations

import io
import os
import shutil
import tarfile
import tempfile
from pathlib import Path

from qdmod.errors import RunFolderError
from qdmod.paper.plan import RunSpec
from qdmod.run.checkpoint_format import (
    CHECKPOINT_NAME,
    LEGACY_NAME,
    LEGACY_PREVIOUS_NAME,
    PREVIOUS_NAME,
)
from qdmod.run.lock import LOCK_NAME

#: The folder of a suite's output directory holding the packed finished runs.
FINISHED_DIR = "finished"
#: How a packed run's file name ends.
SUFFIX = ".tar.xz"
#: Files of a run folder that are never packed: they serve a run still going.
NOT_PACKED = frozenset({CHECKPOINT_NAME, PREVIOUS_NAME, LEGACY_NAME, LEGACY_PREVIOUS_NAME,
                        LOCK_NAME})


def finished_path(root: str | Path, spec: RunSpec | str) -> Path:
    """Where the packed run ``spec`` (or the run keyed so) lives under the suite's ``root``."""
    key = spec if isinstance(spec, str) else spec.key
    return Path(root) / FINISHED_DIR / f"{key}{SUFFIX}"


def _packed_files(directory: Path) -> list[Path]:
    files = sorted(p for p in directory.iterdir() if p.name not in NOT_PACKED)
    folders = [p.name for p in files if not p.is_file()]
    if folders:
        raise ValueError(f"{directory} holds {', '.join(folders)}, which is not a file; "
                         "a finished run folder holds files only")
    return files


def pack(directory: str | Path, target: str | Path) -> Path:
    """Packs the finished run folder ``directory`` into ``target`` (a ``.tar.xz``).

    Every file but the checkpoints and the lock (:data:`NOT_PACKED`) is packed, sorted by
    name, with zero times and owners. ``target`` is written beside itself and renamed
    over, so it is either the old file or the whole new one.

    Returns
    -------
    Path
        ``target``.
    """
    directory, target = Path(directory), Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:xz", preset=9) as tar:
        for path in _packed_files(directory):
            info = tarfile.TarInfo(path.name)
            info.size = path.stat().st_size
            info.mode = 0o644
            with path.open("rb") as handle:
                tar.addfile(info, handle)
    fd, scratch = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(buffer.getvalue())
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(scratch, 0o644)  # mkstemp's 0600 would keep it from other readers
        os.replace(scratch, target)
    except BaseException:
        Path(scratch).unlink(missing_ok=True)
        raise
    return target


def unpack(source: str | Path, directory: str | Path) -> Path:
    """Unpacks the packed run ``source`` into the run folder ``directory``.

    The files go to a folder beside ``directory`` first, which then takes its place, so
    a broken file leaves ``directory`` as it was.

    Raises
    ------
    qdmod.RunFolderError
        ``source`` is not a tar.xz of plain files with plain names (it is named).
    """
    source, directory = Path(source), Path(directory)
    directory.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(dir=directory.parent, prefix=f".{directory.name}."))
    try:
        try:
            with tarfile.open(source, mode="r:xz") as tar:
                members = tar.getmembers()
                bad = [m.name for m in members
                       if not m.isfile() or Path(m.name).name != m.name or m.name in NOT_PACKED]
                if bad:
                    raise RunFolderError(f"{source} holds {', '.join(map(repr, bad))}, "
                                           "not the plain files of a finished run")
                tar.extractall(scratch, filter="data")
        except (tarfile.TarError, EOFError, OSError) as exc:
            if isinstance(exc, FileNotFoundError) and not source.exists():
                raise
            raise RunFolderError(f"{source} is not a readable packed run ({exc}); "
                                   "delete it to run that run again") from exc
        if directory.exists() or directory.is_symlink():
            if directory.is_symlink() or directory.is_file():
                directory.unlink()
            else:
                shutil.rmtree(directory)
        os.replace(scratch, directory)
    finally:
        if scratch.exists():
            shutil.rmtree(scratch)
    return directory


__all__ = ["FINISHED_DIR", "NOT_PACKED", "SUFFIX", "finished_path", "pack",
           "unpack"]
