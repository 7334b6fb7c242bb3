"""The manifest of a run folder: the SHA-256 and size of every file the run wrote there.

``manifest.json`` lists, by their paths relative to the run folder, the files that
:meth:`qdmod.Result.save` and the start of :meth:`qdmod.Optimizer.run` write:
``config.json``, ``metrics.csv``, ``archive.csv``, ``population.csv`` and
``population_genomes.npy`` or ``population_genomes.jsonl``. :func:`verify` checks the
files a command is about to read against it, so a file that was changed, truncated,
extended or deleted after the run wrote it is a one-line
:class:`~qdmod.run.files.RunFolderError` naming it and what to do, never a different
result: ``qdmod resume`` checks ``config.json`` (:meth:`qdmod.Optimizer.resume`);
``qdmod analyse``, ``qdmod replay`` and ``qdmod audit`` check the tables they read
(:func:`qdmod.analysis.load_run`). A folder without a manifest is read without the check
only if it was written by qdmod before 0.2, which wrote none: when its ``config.json``
records qdmod 0.2 or later (``versions``), the missing manifest is itself the error
(it was deleted, and with it every check of the files it listed).

What the manifest does not hash, and why
----------------------------------------
- ``lineage.sqlite`` grows batch by batch while the run goes on, and a resume drops and
  rewrites its batches after the checkpoint. Each batch carries its own checksum instead
  (chained to the one before it, :mod:`qdmod.lineage.store`), which every read of the
  store checks; resume also checks the store's batches against the checkpoint. The
  manifest lists it without a hash (``{"own_checksums": true}``), so that a deleted
  store is an error, not a run analysed as if it had recorded no lineage.
- ``run.lock`` is the lock of a live run (:mod:`qdmod.run.lock`).
- The checkpoints, ``checkpoint.npz`` and ``checkpoint.previous.npz``, verify themselves:
  each holds the SHA-256 of its JSON document and of every array
  (:mod:`qdmod.state_encoding`), checked whenever it is read, and a mismatch is a corrupt
  checkpoint (the previous one is then used, with a warning). Listing them here would
  put two renames where there is one: a checkpoint is renamed into place every few
  batches for the whole run, and a run killed after that rename and before the
  manifest's would leave a good checkpoint that no longer matches the manifest, which
  would look like tampering exactly when resume needs it. A file that carries its own
  digest has no such window.
- What other commands write into the folder (``audit.csv``, ``replay-ID.gif``,
  ``recording.rrd``): no command reads them back.

Writing
-------
:func:`save_files` writes a set of files so that a crash at any moment leaves a folder
that verifies. Every file is first written to a temporary file beside it and hashed;
then the manifest is written listing, for each file, both its new content and the
content it has now (*pending*: either is accepted); then the files are renamed into
place; then the manifest is written again with the new content only. Each write of the
manifest is itself a temporary file renamed over it. The manifest holds the SHA-256 of
its own entries too, so a damaged manifest is reported as such, not as a damaged file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import sqlite3
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from glob import escape as glob_escape
from pathlib import Path
from typing import Any

from qdmod.errors import RunFolderError
from qdmod.run.files import read_json, temporary_path, write_failed

__all__ = ["FIRST_WRITER", "FORMAT", "MANIFEST_NAME", "OWN_CHECKSUMS", "VERSION", "FileEntry",
           "Manifest", "file_entry", "manifest_writer", "read_manifest", "save_files",
           "verify", "write_manifest"]

#: The manifest's file name inside a run folder.
MANIFEST_NAME = "manifest.json"
#: The manifest's ``format`` entry.
FORMAT = "qdmod.manifest"
#: The manifest version written (and the newest one read).
VERSION = 1

#: The first qdmod version (major, minor) that writes a manifest into every run folder:
#: 0.2 (from its first development version on).
FIRST_WRITER = (0, 2)
#: The file that records which qdmod wrote a run (its ``versions``).
_CONFIG_NAME = "config.json"

_HEX = re.compile(r"[0-9a-f]{64}")
_RELEASE = re.compile(r"(\d+)\.(\d+)")
#: What to do about a file that does not match: the end of every mismatch message.
_ADVICE = "restore it from a copy, or re-run the run"


@dataclass(frozen=True)
class FileEntry:
    """The recorded content of one file: its SHA-256 (hex) and size in bytes.

    Both are None for a file that carries its own checksums (:data:`OWN_CHECKSUMS`):
    the manifest records only that it exists.

    Attributes
    ----------
    sha256 : str or None
        64 lowercase hex digits.
    size : int or None
        Bytes.
    """

    sha256: str | None
    size: int | None

    @property
    def own_checksums(self) -> bool:
        """Whether this entry records only that the file exists."""
        return self.sha256 is None

    def to_json(self) -> dict[str, Any]:
        """The entry as the manifest stores it: ``{"sha256": ..., "size": ...}``."""
        if self.own_checksums:
            return {"own_checksums": True}
        return {"sha256": self.sha256, "size": self.size}


#: The entry of a file that checks itself (the lineage store): it must exist, that is all.
OWN_CHECKSUMS = FileEntry(None, None)


@dataclass
class Manifest:
    """A run folder's manifest.

    Attributes
    ----------
    files : dict
        Path relative to the run folder (POSIX) -> :class:`FileEntry`.
    pending : dict
        During a :func:`save_files` that may not have finished: path -> the content the
        file had before it (None: it did not exist), which is accepted too. Empty
        otherwise.
    """

    files: dict[str, FileEntry] = field(default_factory=dict)
    pending: dict[str, FileEntry | None] = field(default_factory=dict)

    def accepts(self, name: str, entry: FileEntry | None) -> bool:
        """Whether a file ``name`` with content ``entry`` (None: absent) is what was written.

        A file recorded with :data:`OWN_CHECKSUMS` is accepted whatever its content,
        if it exists.
        """
        if name in self.pending and _matches(self.pending[name], entry):
            return True
        return _matches(self.files.get(name), entry)

    def to_json(self) -> dict[str, Any]:
        """The manifest as its JSON document, with the SHA-256 of its own entries."""
        document: dict[str, Any] = {
            "format": FORMAT, "version": VERSION,
            "files": {name: entry.to_json() for name, entry in sorted(self.files.items())},
        }
        if self.pending:
            document["pending"] = {name: None if entry is None else entry.to_json()
                                   for name, entry in sorted(self.pending.items())}
        document["sha256"] = _document_digest(document)
        return document


def _matches(recorded: FileEntry | None, entry: FileEntry | None) -> bool:
    """Whether a file in state ``entry`` is in the recorded state (None: absent)."""
    if recorded is None or entry is None:
        return recorded is entry
    return recorded.own_checksums or recorded == entry


def _document_digest(document: Mapping[str, Any]) -> str:
    """The SHA-256 of a manifest document without its own ``sha256`` entry."""
    body = {key: value for key, value in document.items() if key != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


def file_entry(path: str | Path) -> FileEntry:
    """The SHA-256 and size of the file ``path``.

    Raises
    ------
    OSError
        If it cannot be read.
    """
    digest = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
            size += len(chunk)
    return FileEntry(digest.hexdigest(), size)


def _entry(value: Any, where: str) -> FileEntry:
    if value == {"own_checksums": True}:
        return OWN_CHECKSUMS
    if not isinstance(value, dict) or set(value) != {"sha256", "size"} \
            or not isinstance(value["sha256"], str) or not _HEX.fullmatch(value["sha256"]) \
            or not isinstance(value["size"], int) or isinstance(value["size"], bool) \
            or value["size"] < 0:
        raise ValueError(f"its entry for {where} is not a SHA-256 and a size")
    return FileEntry(value["sha256"], value["size"])


def _name(value: Any) -> str:
    parts = value.split("/") if isinstance(value, str) else []
    if not parts or any(p in ("", ".", "..") for p in parts) or "\0" in value:
        raise ValueError(f"it lists {value!r}, which is not a path inside the run folder")
    return str(value)


def _parse(document: dict[str, Any]) -> Manifest:
    """The manifest a JSON document describes; ``ValueError`` saying what is wrong."""
    if document.get("format") != FORMAT:
        raise ValueError("it is not a qdmod manifest (no 'format': 'qdmod.manifest')")
    version = document.get("version")
    if version != VERSION:
        raise ValueError(f"it has version {version!r}; this qdmod reads version {VERSION} "
                         "(a newer qdmod wrote it?)")
    if document.get("sha256") != _document_digest(document):
        raise ValueError("it does not match its own SHA-256: it was changed after the run "
                         f"wrote it; {_ADVICE}")
    files, pending = document.get("files"), document.get("pending", {})
    if not isinstance(files, dict) or not isinstance(pending, dict):
        raise ValueError("its 'files' and 'pending' must be JSON objects")
    return Manifest(
        files={_name(name): _entry(value, name) for name, value in files.items()},
        pending={_name(name): None if value is None else _entry(value, name)
                 for name, value in pending.items()},
    )


def read_manifest(run_dir: str | Path) -> Manifest | None:
    """The manifest of ``run_dir``, or None if it has none.

    Raises
    ------
    RunFolderError
        If ``manifest.json`` exists but is not a readable, intact qdmod manifest (the
        message names it).
    """
    path = Path(run_dir) / MANIFEST_NAME
    if not path.exists() and not path.is_symlink():
        return None
    document = read_json(path)
    try:
        return _parse(document)
    except ValueError as exc:
        raise RunFolderError(f"{path} is not a usable manifest: {exc}") from None


def manifest_writer(run_dir: str | Path) -> str | None:
    """The qdmod version that wrote ``run_dir``, if that version writes manifests.

    It is the ``versions`` entry of the folder's ``config.json`` (recorded by qdmod
    0.2 and later). None for a folder written by an older qdmod (no ``versions``, or a
    version before :data:`FIRST_WRITER`), and for one whose ``config.json`` is missing
    or unreadable: its reader then reports that itself.
    """
    path = Path(run_dir) / _CONFIG_NAME
    try:
        config = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    versions = config.get("versions") if isinstance(config, dict) else None
    version = versions.get("qdmod") if isinstance(versions, dict) else None
    match = _RELEASE.match(version) if isinstance(version, str) else None
    if match is None or (int(match[1]), int(match[2])) < FIRST_WRITER:
        return None
    return str(version)


def write_manifest(run_dir: str | Path, manifest: Manifest) -> Path:
    """Writes ``manifest`` to ``run_dir/manifest.json`` atomically (temporary file, rename).

    Raises
    ------
    OSError
        Naming the manifest, if it cannot be written; the old one is left as it was.
    """
    path = Path(run_dir) / MANIFEST_NAME
    tmp = temporary_path(path)
    try:
        with open(tmp, "w") as f:
            json.dump(manifest.to_json(), f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise write_failed(path, exc) from exc
    return path


def _on_disk(path: Path, hashed: bool = True) -> FileEntry | None:
    """The content of ``path`` now (None: absent, or not a readable file).

    With ``hashed`` False, :data:`OWN_CHECKSUMS` for a file that exists.
    """
    try:
        if not path.is_file():
            return None
        return file_entry(path) if hashed else OWN_CHECKSUMS
    except OSError:
        return None


def _remove_stale_temporaries(run_dir: Path, names: Iterable[str]) -> None:
    """Removes the temporary files (``.NAME.PID.tmp``) that a killed save left for ``names``.

    Those of a process that is still alive (another host's, or a live writer) are kept.
    """
    for name in names:
        path = run_dir / name
        for tmp in path.parent.glob(f".{glob_escape(path.name)}.*.tmp"):
            pid = tmp.name[len(path.name) + 2:-len(".tmp")]
            if pid.isdigit() and (int(pid) == os.getpid() or not _alive(int(pid))):
                with contextlib.suppress(OSError):
                    tmp.unlink()


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, another user's
        return True
    return True


def save_files(run_dir: str | Path, writers: Mapping[str, Callable[[Path], Any]],
               own_checksums: Iterable[str] = ()) -> None:
    """Writes files into ``run_dir`` and records them in its manifest, crash-safely.

    See the module docstring: a crash at any moment leaves every file either as it was
    or new, and a manifest that accepts what is there. Entries of files not written now
    are kept.

    Parameters
    ----------
    run_dir : str or Path
        The run folder (it must exist).
    writers : mapping
        File name (relative to ``run_dir``) -> a function that writes the whole file at
        the path it is given (a temporary path beside the file).
    own_checksums : iterable of str
        Files (written now, or already in place) that check their own content: they
        are listed as :data:`OWN_CHECKSUMS`, not hashed.

    Raises
    ------
    OSError
        If a file or the manifest cannot be written (disk full, read-only folder): the
        message names it, and every file and the manifest are left as they were.
    """
    run_dir = Path(run_dir)
    _remove_stale_temporaries(run_dir, [*writers, MANIFEST_NAME])
    temporaries: dict[str, Path] = {}
    try:
        for name, write in writers.items():
            path = run_dir / name
            temporaries[name] = temporary_path(path)
            try:
                write(temporaries[name])
            except (OSError, sqlite3.Error) as exc:
                raise write_failed(path, exc) from exc
        own = set(own_checksums)
        new = {name: OWN_CHECKSUMS if name in own else file_entry(tmp)
               for name, tmp in temporaries.items()}
        new.update({name: OWN_CHECKSUMS for name in own})
        try:
            old = read_manifest(run_dir)
        except RunFolderError:  # a damaged manifest: what is written now replaces it
            old = None
        before: dict[str, FileEntry | None] = {}
        for name in new:
            now = _on_disk(run_dir / name, hashed=name not in own)
            trusted = old is None or old.accepts(name, now)
            before[name] = now if trusted else (None if old is None else old.files.get(name))
        files = {**(old.files if old is not None else {}), **new}
        write_manifest(run_dir, Manifest(files, pending=before))
        for name in list(temporaries):
            path = run_dir / name
            try:
                os.replace(temporaries[name], path)
            except OSError as exc:
                raise write_failed(path, exc) from exc
            del temporaries[name]
        write_manifest(run_dir, Manifest(files))
    finally:
        for tmp in temporaries.values():
            tmp.unlink(missing_ok=True)


def verify(run_dir: str | Path, names: Iterable[str]) -> bool:
    """Checks the files ``names`` of ``run_dir`` against its manifest.

    A file the manifest does not list and that does not exist is fine (an optional file
    the run did not write).

    Parameters
    ----------
    run_dir : str or Path
        The run folder.
    names : iterable of str
        The files about to be read, relative to ``run_dir``.

    Returns
    -------
    bool
        Whether the files were checked: False for a folder without a manifest written
        by qdmod before 0.2 (:func:`manifest_writer`), which is read without the check.

    Raises
    ------
    RunFolderError
        One line naming the first file that differs from what the run wrote (changed,
        truncated or extended, missing, or not written by the run) and what to do; or
        naming the manifest if it is damaged, or missing from a folder whose
        ``config.json`` says a qdmod that writes one wrote it.
    """
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    where = run_dir / MANIFEST_NAME
    if manifest is None:
        writer = manifest_writer(run_dir)
        if writer is not None:
            raise RunFolderError(
                f"{where} is missing, but {run_dir / _CONFIG_NAME} says qdmod {writer} "
                f"wrote the run, which writes one: it was deleted or moved after the run "
                f"wrote it, so no file of the run can be checked; {_ADVICE}")
        return False
    for name in names:
        path = run_dir / name
        exists = path.exists() or path.is_symlink()
        recorded = manifest.files.get(name)
        if exists and recorded is not None and recorded.own_checksums:
            continue  # it checks itself; the manifest says only that it is there
        try:
            now = file_entry(path) if exists else None
        except OSError as exc:
            raise RunFolderError(f"{path} cannot be read: "
                                 f"{exc.strerror or type(exc).__name__}") from None
        if manifest.accepts(name, now):
            continue
        if now is None:
            raise RunFolderError(f"{path} is missing, but {where} lists it: it was deleted "
                                 f"or moved after the run wrote it; {_ADVICE}")
        if recorded is None:
            raise RunFolderError(f"{path} is not listed in {where}: the run did not write "
                                 "it; remove it, or re-run the run")
        if now.size != recorded.size and name not in manifest.pending:
            raise RunFolderError(
                f"{path} has {now.size} bytes, not the {recorded.size} recorded in {where}: "
                f"it was truncated or extended after the run wrote it; {_ADVICE}")
        raise RunFolderError(f"{path} does not match its SHA-256 in {where}: it was changed "
                             f"after the run wrote it; {_ADVICE}")
    return True
