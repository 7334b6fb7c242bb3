"""Reading and writing a run folder's files, with errors that name the file.

A run folder is shared, copied and edited by hand; whatever is wrong with one of its
files, reading it is either right or a :class:`RunFolderError` naming the file, never a
bare ``json`` or pandas traceback (``Expecting value: line 1 column 1 (char 0)``,
``KeyError: 'best_fitness'``). Writing one (:func:`qdmod.run.manifest.save_files`) leaves it
either as it was or complete, and a failure is an ``OSError`` naming it
(:func:`write_failed`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from qdmod.errors import RunFolderError, one_line


def read_json(path: Path) -> dict[str, Any]:
    """The JSON object in ``path``.

    Raises
    ------
    RunFolderError
        If the file cannot be read, is not valid JSON (the message gives the line and
        column) or holds something other than an object.
    """
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise RunFolderError(f"{path} cannot be read: {one_line(exc)}") from None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RunFolderError(f"{path} is not valid JSON (line {exc.lineno}, column "
                             f"{exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise RunFolderError(f"{path} is not valid JSON (nested too deeply)") from None
    if not isinstance(value, dict):
        raise RunFolderError(f"{path} must hold a JSON object, not "
                             f"{type(value).__name__}")
    return value


def read_csv(path: Path, required: Sequence[str] = ()) -> pd.DataFrame:
    """The table in the CSV file ``path``, with at least the ``required`` columns.

    Raises
    ------
    RunFolderError
        If the file cannot be read, is empty, is not a CSV table, or lacks a required
        column (the message names the missing ones).
    """
    try:
        frame = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise RunFolderError(f"{path} is empty") from None
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, ValueError) as exc:
        raise RunFolderError(f"{path} is not a readable CSV table: {one_line(exc)}") from None
    missing = [column for column in required if column not in frame.columns]
    if missing:
        raise RunFolderError(f"{path} lacks the column(s) {', '.join(missing)}")
    return frame


def temporary_path(path: Path) -> Path:
    """Where a file ``path`` of a run folder is written before it is renamed into place.

    A hidden file beside it that names this process: ``.NAME.PID.tmp``.
    """
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def write_failed(path: Path, exc: BaseException) -> OSError:
    """The ``OSError`` for a write of ``path`` that failed with ``exc`` (its errno kept).

    Its message names ``path`` and says the file is left as it was.
    """
    errno = getattr(exc, "errno", None)
    reason = getattr(exc, "strerror", None) or str(exc)
    return OSError(errno, f"could not write {path}: {reason}; it is left as it was")
