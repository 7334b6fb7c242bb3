"""Reads of a pyribs archive that gather only what is asked for (its private reads).

This is the one module that reads pyribs' private attributes during a run.

pyribs' own reads (``data``, ``retrieve``, ``sample_elites``) copy every field of the
elites they return: the genomes, and qdmod's ids, parents and births too; its
``index_of`` checks its input again although ``add`` just did. MAP-Elites and the
:class:`~qdmod.strategies.CuriosityEmitter` need less per batch: the id of every cell's
elite (to see which children became elites), the genomes and ids of the parents they
draw, and the cells of the children. An :class:`ArchiveReader` gives these; each of its
reads has a public-API path that works on any pyribs archive, and a faster one for the
archives whose storage it knows. ``python -m benchmarks.archive_reads`` times both.

Private reads kept, only for ``GridArchive``, ``CVTArchive`` and ``CategoricalArchive``
(pyribs 0.12: ``ribs/archives/_array_store.py``, ``_grid_archive.py``, ...), because the
public read each replaces is measurably slower:

* :meth:`ArchiveReader.sample_cells`: ``archive._rng`` and
  ``archive._store._props["occupied_list"]``, instead of ``sample_elites(n)["index"]``
  (which copies every field of every drawn elite);
* :meth:`ArchiveReader.field_at`: ``archive._store._fields[name]``, instead of
  ``data(["index", name])`` and a search of the indices;
* :meth:`ArchiveReader.cell_values`: ``archive._store._props["occupied"]`` and
  ``archive._store._fields[name]``, instead of ``data(["index", name])``.

:meth:`ArchiveReader.cells_of` reads only public properties (``dims``,
``lower_bounds``, ``interval_size``, ``epsilon``) to apply ``GridArchive.index_of``'s
formula without its input checks (the measures were checked by the ``add`` they come
from). Besides this module, only :mod:`qdmod.strategies.archive_state` reads pyribs
internals: a ``GridArchive`` has no public API to save and restore its state bit for bit.

The reads only read; the archive is left exactly as pyribs' own reads leave it (the same
generator advanced by the same draw). ``tests/strategies/test_archive_reads.py``
compares both paths with pyribs' public reads on the installed pyribs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from ribs.archives import ArchiveBase, CategoricalArchive, CVTArchive, GridArchive

__all__ = ["BATCH_RULE_ARCHIVES", "ArchiveReader", "cell_values", "cells_of", "field_at",
           "follows_batch_rule", "knows_storage", "sample_cells", "sample_fields"]

#: The pyribs archives whose ``add`` keeps, of the children with a positive status in one
#: cell, the first of highest objective (pyribs 0.12: ``GridArchive.add``; CVTArchive
#: and CategoricalArchive share its code), and whose store this module reads directly.
BATCH_RULE_ARCHIVES: tuple[type[Any], ...] = (GridArchive, CVTArchive, CategoricalArchive)


def knows_storage(archive: ArchiveBase) -> bool:
    """Whether the fast, private reads apply: one of :data:`BATCH_RULE_ARCHIVES`.

    A subclass counts only if it keeps the base class's ``sample_elites`` (a subclass
    that draws its own way is read through the public API).
    """
    for cls in BATCH_RULE_ARCHIVES:
        if isinstance(archive, cls):
            return type(archive).sample_elites is cls.sample_elites
    return False


def follows_batch_rule(archive: ArchiveBase) -> bool:
    """Whether ``archive.add`` keeps, per cell, the first child of highest objective.

    True for the classes of :data:`BATCH_RULE_ARCHIVES` and subclasses that keep their
    ``add``; others (ProximityArchive, SlidingBoundariesArchive, ...) are read back after
    the add.
    """
    for cls in BATCH_RULE_ARCHIVES:
        if isinstance(archive, cls):
            return type(archive).add is cls.add
    return False


class ArchiveReader:
    """The reads of one archive, with the path (private or public) chosen once.

    Parameters
    ----------
    archive : ribs.archives.ArchiveBase
        Any pyribs archive that stores elites in cells (``cells``, ``index_of``).
    public : bool
        Read through pyribs' public API even where a faster private read is known
        (for comparisons and tests).
    """

    def __init__(self, archive: ArchiveBase, public: bool = False) -> None:
        self.archive = archive
        #: Whether the private reads apply (:func:`knows_storage`).
        self.private = knows_storage(archive) and not public
        grid: Any = archive
        self._grid = None
        if isinstance(archive, GridArchive) and type(archive).index_of is \
                GridArchive.index_of and not public:
            dims = np.asarray(grid.dims)
            strides = np.ones(len(dims), dtype=np.int64)
            strides[:-1] = np.cumprod(dims[::-1])[::-1][1:]  # C order, as ravel_multi_index
            self._grid = (dims, grid.lower_bounds, grid.epsilon, grid.interval_size,
                          dims - 1, strides, archive.dtypes["measures"])

    def sample_cells(self, n: int) -> np.ndarray:
        """The cells of ``n`` elites drawn as ``archive.sample_elites(n)`` draws them.

        The same generator is advanced by the same draw (uniform, with replacement), so
        calling this instead of ``sample_elites`` changes nothing that follows.

        Returns
        -------
        numpy.ndarray
            ``(n,)`` archive indices, ``sample_elites(n)["index"]``.

        Raises
        ------
        IndexError
            If the archive is empty, as ``sample_elites`` does.
        """
        archive: Any = self.archive
        if not self.private:
            return np.asarray(archive.sample_elites(n)["index"])
        store = archive._store
        if len(store) == 0:
            raise IndexError("No elements in archive.")
        # Generator.choice(k, size=n, replace=True) is integers(0, k, size=n) (int64): the
        # same draw, without choice's argument handling (half the time at n = 64)
        drawn = archive._rng.integers(0, len(store), size=n, dtype=np.int64)
        return np.asarray(store._props["occupied_list"][drawn])

    def field_at(self, field: str, cells: np.ndarray) -> np.ndarray:
        """The values of ``field`` at occupied ``cells`` (a new array, one row per cell).

        Parameters
        ----------
        field : str
            Any field of the archive, ``"solution"`` included.
        cells : numpy.ndarray
            Archive indices of occupied cells (what :meth:`sample_cells` returns).
            Through the public API an empty cell is an ``IndexError``; the private read
            gives whatever the store holds there.

        Returns
        -------
        numpy.ndarray
            ``(len(cells), *shape)`` of the field's dtype.
        """
        if self.private:
            held: np.ndarray = self.archive._store._fields[field][cells]  # type: ignore[attr-defined]
            return held
        archive: Any = self.archive
        index, values = archive.data(["index", field], return_type="tuple")
        index = np.asarray(index)
        cells = np.asarray(cells)
        order = np.argsort(index)
        rows = order[np.minimum(np.searchsorted(index, cells, sorter=order),
                                max(len(order) - 1, 0))] if len(order) else cells[:0]
        if len(rows) != len(cells) or np.any(index[rows] != cells):
            raise IndexError("field_at() of a cell with no elite")
        return np.asarray(values)[rows]

    def sample_fields(self, n: int, fields: Sequence[str]) -> dict[str, np.ndarray]:
        """``n`` elites drawn as ``archive.sample_elites(n)`` draws them, only ``fields``.

        Returns
        -------
        dict of numpy.ndarray
            ``"index"`` (``(n,)`` archive indices) and each of ``fields`` (``(n, ...)``).

        Raises
        ------
        IndexError
            If the archive is empty, as ``sample_elites`` does.
        """
        if not self.private:
            elites = self.archive.sample_elites(n)
            return {name: np.asarray(elites[name]) for name in ("index", *fields)}
        cells = self.sample_cells(n)
        return {"index": cells, **{name: self.field_at(name, cells) for name in fields}}

    def cell_values(self, field: str, empty: int | float) -> np.ndarray:
        """The value of ``field`` for every cell's elite, ``empty`` where a cell has none.

        Parameters
        ----------
        field : str
            A scalar field of the archive (``"id"``, ``"objective"``, ...).
        empty : int or float
            The value of an empty cell.

        Returns
        -------
        numpy.ndarray
            ``(archive.cells,)`` a new array, indexed by archive index.
        """
        archive: Any = self.archive
        if self.private:
            store = archive._store
            return np.where(store._props["occupied"], store._fields[field], empty)
        index, values = archive.data(["index", field], return_type="tuple")
        out = np.full(int(archive.cells), empty,
                      dtype=np.result_type(archive.dtypes[field], np.asarray(empty)))
        out[index] = values
        return out

    def cells_of(self, measures: np.ndarray) -> np.ndarray:
        """``archive.index_of(measures)`` for measures that ``archive.add`` accepted.

        For a ``GridArchive`` (not a subclass with its own ``index_of``) the formula of
        pyribs' ``GridArchive.index_of`` is applied to its public properties, without
        the shape and finiteness checks (the measures passed them in ``add``); any
        other archive is asked.

        Parameters
        ----------
        measures : numpy.ndarray
            ``(n, measure_dim)`` measures.

        Returns
        -------
        numpy.ndarray
            ``(n,)`` integer archive indices.
        """
        if self._grid is None:
            return np.asarray(cast(Any, self.archive).index_of(measures))
        dims, lower, epsilon, interval, top, strides, dtype = self._grid
        measures = np.asarray(measures, dtype=dtype)
        indices = ((dims * (measures - lower) + epsilon) / interval).astype(np.int32)
        # np.clip(indices, 0, dims - 1) and ravel_multi_index, in fewer NumPy calls
        index: np.ndarray = np.minimum(np.maximum(indices, 0), top) @ strides
        return index


def sample_cells(archive: ArchiveBase, n: int) -> np.ndarray:
    """:meth:`ArchiveReader.sample_cells` of ``archive``."""
    return ArchiveReader(archive).sample_cells(n)


def field_at(archive: ArchiveBase, field: str, cells: np.ndarray) -> np.ndarray:
    """:meth:`ArchiveReader.field_at` of ``archive``."""
    return ArchiveReader(archive).field_at(field, cells)


def sample_fields(archive: ArchiveBase, n: int,
                  fields: Sequence[str]) -> dict[str, np.ndarray]:
    """:meth:`ArchiveReader.sample_fields` of ``archive``."""
    return ArchiveReader(archive).sample_fields(n, fields)


def cell_values(archive: ArchiveBase, field: str, empty: int | float) -> np.ndarray:
    """:meth:`ArchiveReader.cell_values` of ``archive``."""
    return ArchiveReader(archive).cell_values(field, empty)


def cells_of(archive: ArchiveBase, measures: np.ndarray) -> np.ndarray:
    """:meth:`ArchiveReader.cells_of` of ``archive``."""
    return ArchiveReader(archive).cells_of(measures)
