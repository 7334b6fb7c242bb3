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
from typing import TYPE_CHECKING, Any

from qdmod.errors import RunFolderError, one_line

if TYPE_CHECKING:
    import pandas as pd  # imported on first use: import qdmod stays cheap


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
    import pandas as pd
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


#: The parent columns of a run's tables: ids, empty in a CSV file (NULL in SQL) for none.
PARENT_COLUMNS = ("parent_0", "parent_1")
#: A missing parent's id in qdmod's arrays (:data:`qdmod.individuals.NO_PARENT`), and in
#: the CSV files of earlier qdmod versions.
_NO_PARENT = -1


def nullable_parents(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with its parent columns as pandas' nullable ``Int64``, <NA> for none.

    Written by ``to_csv``, a missing parent is an empty cell. ``-1`` (how qdmod's
    arrays, and the CSV files of earlier versions, mark no parent) and NaN (an empty
    cell read by ``pd.read_csv``) both become <NA>; ``frame`` is left unchanged.
    """
    import pandas as pd
    present = [c for c in PARENT_COLUMNS if c in frame.columns]
    if not present:
        return frame
    frame = frame.copy()
    for column in present:
        values = pd.to_numeric(frame[column], errors="raise").astype("Float64")
        frame[column] = values.mask(values == _NO_PARENT).astype("Int64")
    return frame


def descriptor_labels(names: Sequence[str] | None, count: int) -> list[str]:
    """The names of ``count`` descriptors: ``names``, else ``measure_0`` ... (a task without).

    Raises
    ------
    ValueError
        If ``names`` does not hold ``count`` names.
    """
    if names is None or not len(names):
        return [f"measure_{j}" for j in range(count)]
    if len(names) != count:
        raise ValueError(f"{len(names)} descriptor names for {count} descriptors")
    return list(names)


def archive_frame(archive: Any, descriptor_names: Sequence[str] | None = None) -> pd.DataFrame:
    """A pyribs archive's elites as ``archive.csv`` holds them: one name per column.

    ``archive.data(return_type="pandas")`` with pyribs' ``measures_0`` ... under the
    task's descriptor names (:func:`descriptor_labels`) and qdmod's ``parents_0``,
    ``parents_1`` field as ``parent_0``, ``parent_1`` (nullable, empty in CSV for none),
    as in ``population.csv``, the lineage's tables and SQL. The other columns keep
    pyribs' names (``solution_0`` ..., ``objective``, ``threshold``, ``index``).
    """
    frame = archive.data(return_type="pandas")
    names = descriptor_labels(descriptor_names, int(archive.measure_dim))
    renames = {f"measures_{j}": name for j, name in enumerate(names)}
    renames.update({f"parents_{j}": f"parent_{j}" for j in range(2)})
    return nullable_parents(frame.rename(columns=renames))


def read_run_table(frame: pd.DataFrame, descriptor_names: Sequence[str] | None = None
                   ) -> pd.DataFrame:
    """An ``archive.csv`` or ``population.csv`` table in today's names, whatever wrote it.

    Reads the names of earlier qdmod versions: pyribs' ``measures_0`` ... become
    ``descriptor_names`` (when given), ``parents_0``/``parents_1`` become
    ``parent_0``/``parent_1``; the parent columns are nullable ``Int64``, <NA> for
    none (an empty cell, or ``-1`` in files of earlier qdmod versions).
    """
    renames: dict[str, str] = {f"parents_{j}": f"parent_{j}" for j in range(2)
                               if f"parents_{j}" in frame.columns
                               and f"parent_{j}" not in frame.columns}
    if descriptor_names is not None:
        renames.update({f"measures_{j}": name for j, name in enumerate(descriptor_names)
                        if f"measures_{j}" in frame.columns and name not in frame.columns})
    return nullable_parents(frame.rename(columns=renames))
