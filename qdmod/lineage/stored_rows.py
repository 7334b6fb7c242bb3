"""Reading a lineage store's rows back: as arrays, batch by batch, for checking.

:class:`Columns` is what :meth:`qdmod.lineage.LineageStore.columns` gives;
:func:`batch_rows` rebuilds one batch from its rows as read, for its checksum.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qdmod.individuals import NO_PARENT
from qdmod.lineage.batch_rows import BatchRows


@dataclass(frozen=True)
class Columns:
    """Every recorded individual and event, as arrays (row ``i`` of each is one individual).

    Individuals are in id order, events in the order they happened.

    Attributes
    ----------
    ids, parents, births, batches : numpy.ndarray
        ``(n,)``, ``(n, 2)``, ``(n,)``, ``(n,)`` int64.
    fitness : numpy.ndarray
        ``(n,)`` float64, NaN where the evaluation failed.
    descriptors : numpy.ndarray
        ``(n, d)`` float64.
    status, operators, errors, genomes : numpy.ndarray
        ``(n,)`` object; ``genomes`` holds the genomes' texts when they were read
        (``columns(genomes=True)``), else None.
    event_ids, event_evaluations, event_batches : numpy.ndarray
        int64, one entry per membership event.
    event_entered : numpy.ndarray
        bool, True for an entering event, False for a leaving one.
    """

    ids: np.ndarray
    parents: np.ndarray
    births: np.ndarray
    batches: np.ndarray
    fitness: np.ndarray
    descriptors: np.ndarray
    status: np.ndarray
    operators: np.ndarray
    errors: np.ndarray
    genomes: np.ndarray
    event_ids: np.ndarray
    event_evaluations: np.ndarray
    event_batches: np.ndarray
    event_entered: np.ndarray



def wal_mode(path: Path) -> bool:
    """Whether the SQLite file's header says WAL mode (its read and write versions 2)."""
    try:
        with path.open("rb") as file:
            header = file.read(20)
    except OSError:
        return False
    return len(header) == 20 and header[18] == 2 and header[19] == 2


def batch_column(rows: list[tuple[Any, ...]]) -> int:
    """The batch of the rows read for one batch (-1 if they differ).

    The rows as :func:`~qdmod.lineage.store_checks.checked_batches` reads them.
    """
    values = {row[4] for row in rows}
    return values.pop() if len(values) == 1 else -1


def interned(values: Sequence[Any], vocabulary: dict[Any, Any]) -> np.ndarray:
    """``values`` as an object array sharing one object per distinct value.

    SQLite gives a new ``str`` for every row; a million rows of "mutation" would be a
    million strings.
    """
    return np.array([vocabulary.setdefault(v, v) for v in values], dtype=object)


def batch_rows(b: int, evaluation: int, rows: list[tuple[Any, ...]],
                changes: list[tuple[Any, ...]], d: int, enter: str,
                genomes: bool, vocabulary: dict[Any, Any], info: bool = False) -> BatchRows:
    """One batch's rows as read back.

    The columns are those :func:`~qdmod.lineage.store_checks.checked_batches` reads.

    ``vocabulary`` interns the text columns across batches (:func:`interned`). With
    ``info``, the last column of each row is its ``evaluation_info`` text (or None).
    """
    n = len(rows)
    values = list(zip(*rows, strict=True)) if n else \
        [()] * (9 + d + int(genomes) + int(info))
    texts = values[9 + d + int(genomes)] if info else ()
    ids = np.array(values[0], dtype=np.int64)
    parents = np.array([values[1], values[2]], dtype=np.int64).T.reshape(n, 2)
    descriptors = np.array(values[6:6 + d], dtype=np.float64).T.reshape(n, d)
    event_ids = np.array([c[0] for c in changes], dtype=np.int64)
    came = np.array([c[1] == enter for c in changes], dtype=bool)
    return BatchRows(
        batch=b, evaluation=int(evaluation), ids=ids, parents=parents,
        births=np.array(values[3], dtype=np.int64),
        fitness=np.array(values[5], dtype=np.float64), descriptors=descriptors,
        status=interned(values[6 + d], vocabulary),
        operators=interned(values[7 + d], vocabulary),
        errors=interned(values[8 + d], vocabulary),
        genomes=list(values[9 + d]) if genomes and any(v is not None for v in values[9 + d])
        else None,
        entered=np.sort(event_ids[came]), left=np.sort(event_ids[~came]),
        info=list(texts) if any(t is not None for t in texts) else None,
    )


def info_values(text: str) -> dict[str, Any]:
    """One ``evaluation_info`` text as name -> float (or list of floats), null as NaN.

    Raises
    ------
    ValueError
        If ``text`` is not a JSON object (a damaged row).
    """
    values = json.loads(text)
    if not isinstance(values, dict):
        raise ValueError(f"an evaluation_info row is not a JSON object: {text[:80]!r}")
    return {name: _nan_for_null(value) for name, value in values.items()}


def _nan_for_null(value: Any) -> Any:
    if isinstance(value, list):
        return [_nan_for_null(v) for v in value]
    return math.nan if value is None else float(value)


def depths(root: int, ids: np.ndarray, parent_0: np.ndarray,
            parent_1: np.ndarray) -> np.ndarray:
    """Generations from ``root`` to each of ``ids`` along the shortest path (BFS)."""
    parents = {int(i): (int(a), int(b)) for i, a, b in zip(ids, parent_0, parent_1,
                                                            strict=True)}
    depth = {root: 0}
    frontier = deque([root])
    while frontier:
        child = frontier.popleft()
        for parent in parents.get(child, ()):
            if parent != NO_PARENT and parent not in depth and parent in parents:
                depth[parent] = depth[child] + 1
                frontier.append(parent)
    return np.array([depth.get(int(i), -1) for i in ids], dtype=np.int64)
