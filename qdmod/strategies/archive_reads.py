"""Reads of a pyribs ``GridArchive`` that gather one field, not every field of each elite.

pyribs' own reads (``data``, ``retrieve``, ``sample_elites``) copy every field of the
elites they return: the genomes, and qdmod's ids, parents and births too.
MAP-Elites needs less per batch: the id of every cell's elite (to see which children
became elites) and the genomes and ids of the parents it draws. Gathering only those
is what keeps :class:`~qdmod.strategies.MapElites` within a few percent of a raw
pyribs loop on a cheap task (``benchmarks/sphere_overhead.py``).

Like :mod:`qdmod.strategies.archive_state`, these functions read pyribs internals
(pyribs 0.12, ``ribs/archives/_array_store.py`` and ``_grid_archive.py``): the store's
``_fields`` (one array per field over all cells), ``_props["occupied"]`` and
``_props["occupied_list"]``, and the archive's ``_rng``. They only read; the archive
is left exactly as pyribs' own reads leave it. ``tests/strategies/test_archive_reads.py``
compares each with the public read it replaces, on the installed pyribs.
"""

from __future__ import annotations

import numpy as np
from ribs.archives import GridArchive

__all__ = ["cell_values", "field_at", "sample_cells"]


def cell_values(archive: GridArchive, field: str, empty: int | float) -> np.ndarray:
    """The value of ``field`` for every cell's elite, ``empty`` where a cell has none.

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        The archive to read.
    field : str
        A scalar field of the archive (``"id"``, ``"objective"``, ...).
    empty : int or float
        The value of an empty cell.

    Returns
    -------
    numpy.ndarray
        ``(archive.cells,)`` a new array, indexed by archive index.
    """
    store = archive._store
    return np.where(store._props["occupied"], store._fields[field], empty)


def sample_cells(archive: GridArchive, n: int) -> np.ndarray:
    """The cells of ``n`` elites drawn as ``archive.sample_elites(n)`` draws them.

    The same generator is advanced by the same draw (uniform, with replacement), so
    calling this instead of ``sample_elites`` changes nothing that follows. An archive
    whose class overrides ``sample_elites`` is asked to draw itself.

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        A non-empty archive.
    n : int
        How many elites to draw.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` archive indices, ``sample_elites(n)["index"]``.

    Raises
    ------
    IndexError
        If the archive is empty, as ``sample_elites`` does.
    """
    if type(archive).sample_elites is not GridArchive.sample_elites:
        # an archive that draws its own way (a subclass): its own draw, all fields
        return np.asarray(archive.sample_elites(n)["index"])
    if archive.empty:
        raise IndexError("No elements in archive.")
    store = archive._store
    drawn = archive._rng.choice(len(store), size=n, replace=True)
    return np.asarray(store._props["occupied_list"][drawn])


def field_at(archive: GridArchive, field: str, cells: np.ndarray) -> np.ndarray:
    """The values of ``field`` at occupied ``cells`` (a new array, one row per cell).

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        The archive to read.
    field : str
        Any field of the archive, ``"solution"`` included.
    cells : numpy.ndarray
        Archive indices of occupied cells (what :func:`sample_cells` returns); the
        value read at an empty cell is whatever the store holds there.

    Returns
    -------
    numpy.ndarray
        ``(len(cells), *shape)`` of the field's dtype.
    """
    return archive._store._fields[field][cells]
