"""A pyribs ``GridArchive`` as data (a :mod:`qdmod.state_encoding` tree), and back.

:func:`archive_state` records everything of an archive that changes after it is built,
and :func:`load_archive_state` writes it into an archive just built with the same
parameters (by ``task.descriptor_space.make_archive``), so that the two are
indistinguishable to every later ``add``, ``sample_elites``, ``retrieve``, ``data``,
``stats`` and ``best_elite``. Arrays are copied, never rebuilt by re-adding elites, so
sums of objectives stay bit for bit the same.

pyribs has no public API for this, so both functions read and write pyribs internals
(pyribs 0.12.2, ``ribs/archives/_grid_archive.py`` and ``_array_store.py``):

* ``GridArchive._store``, its ``ArrayStore``: every array of ``_store._fields`` (the
  solution, objective, measures, threshold and extra fields, over all cells, occupied
  or not) and ``_store._props`` (``capacity``, ``occupied``, ``n_occupied``,
  ``occupied_list``, ``updates``);
* ``GridArchive._rng`` (the generator of ``sample_elites``), ``_best_elite``,
  ``_objective_sum`` and ``_stats`` (an ``ArchiveStats``);
* the attributes set by construction (:data:`LAYOUT_ATTRIBUTES`), which are compared
  with the saved ones, not restored.

Any other attribute of the archive or of its store (one a new pyribs version adds) is a
:class:`~qdmod.state_encoding.StateError` at :func:`archive_state`, so that a checkpoint
never silently misses state; ``tests/strategies/test_archive_state.py`` pins these names
against the installed pyribs.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from ribs.archives import ArchiveStats, GridArchive

from qdmod.state_encoding import (
    StateError,
    generator_from_state,
    generator_state,
    genomes_from_state,
    genomes_state,
)

__all__ = ["ARCHIVE_ATTRIBUTES", "DROPPED_FIELDS", "LAYOUT_ATTRIBUTES", "PROPS",
           "STATS_FIELDS", "STORE_ATTRIBUTES", "archive_state", "load_archive_state"]

#: ``GridArchive`` attributes that change after construction: saved and restored.
ARCHIVE_ATTRIBUTES = ("_rng", "_store", "_best_elite", "_objective_sum", "_stats")
#: ``GridArchive`` attributes its construction sets from the task: saved and compared
#: (``_interval_size`` and ``_boundaries`` follow from the bounds and are not saved).
LAYOUT_ATTRIBUTES = ("_solution_dim", "_objective_dim", "_measure_dim", "_dims",
                     "_lower_bounds", "_upper_bounds", "_interval_size", "_boundaries",
                     "_epsilon", "_learning_rate", "_threshold_min", "_qd_score_offset")
#: ``ArrayStore`` attributes: ``_fields`` and ``_props`` are saved; ``_xp`` and
#: ``_device`` must be NumPy's (checked); the rest are ``functools.cached_property``
#: values derived from the fields' names, shapes and dtypes, which a restore keeps.
STORE_ATTRIBUTES = ("_xp", "_device", "_props", "_fields", "field_desc", "dtypes",
                    "dtypes_with_index", "field_list", "field_list_with_index")
#: The keys of ``ArrayStore._props``, all saved.
PROPS = ("capacity", "occupied", "n_occupied", "occupied_list", "updates")
#: The fields of ``ribs.archives.ArchiveStats``, all saved.
STATS_FIELDS = ("num_elites", "coverage", "qd_score", "norm_qd_score", "obj_max", "obj_mean")

#: Fields that qdmod archives once stored and no longer do, ignored when a saved state
#: has them: ``operator`` (stored until 2026-12-24; it follows from the parents,
#: :func:`qdmod.individuals.operators_from_parents`).
DROPPED_FIELDS = ("operator",)
#: The entries of an archive state.
_ENTRIES = ("layout", "fields", "props", "rng", "best_elite", "objective_sum", "stats")
#: The layout attributes that are saved and compared (the others follow from them).
_COMPARED = ("_solution_dim", "_dims", "_lower_bounds", "_upper_bounds", "_epsilon",
             "_learning_rate", "_threshold_min", "_qd_score_offset")


def archive_state(archive: GridArchive, representation: Any) -> dict[str, Any]:
    """The state of ``archive`` as data: its store, generator, best elite and statistics.

    The result shares no array with the archive: later adds do not change it.

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        A pyribs ``GridArchive`` on NumPy arrays (qdmod's archives are).
    representation : qdmod.Representation
        The archive's genomes' representation: an object ``solution`` field (robot
        morphologies) is stored as the JSON of each occupied cell's genome
        (:func:`~qdmod.state_encoding.genomes_state`). Other object fields (none of
        qdmod's own) are stored as they are, so they must hold plain values
        (``None``, ``str``, numbers).

    Returns
    -------
    dict
        A :mod:`qdmod.state_encoding` tree with the entries ``layout`` (what construction
        set: field names, shapes and dtypes, dims, bounds, epsilon, learning rate,
        threshold_min, qd_score_offset), ``fields`` (every field's array over all
        cells), ``props`` (the store's occupancy and update counters), ``rng``,
        ``best_elite``, ``objective_sum`` and ``stats``.

    Raises
    ------
    qdmod.state_encoding.StateError
        The archive is not a NumPy ``GridArchive`` or has attributes this module does
        not know (another pyribs version).
    """
    store = _checked_store(archive)
    props = store._props
    occupied = np.asarray(props["occupied"])
    cells = np.flatnonzero(occupied).astype(np.int64)
    fields: dict[str, Any] = {}
    for name, array in store._fields.items():
        if _is_genome_field(name, array):
            fields[name] = {"cells": cells,
                            "genomes": genomes_state(array[cells], representation)}
        else:
            fields[name] = array.copy()
    best = archive._best_elite
    return {
        "layout": _layout(archive),
        "fields": fields,
        "props": {"capacity": int(props["capacity"]), "occupied": occupied.copy(),
                  "n_occupied": int(props["n_occupied"]),
                  "occupied_list": np.asarray(props["occupied_list"]).copy(),
                  "updates": [int(n) for n in props["updates"]]},
        "rng": generator_state(archive._rng),
        "best_elite": None if best is None else _best_elite_state(archive, best,
                                                                  representation),
        "objective_sum": _copied(archive._objective_sum),
        "stats": {name: _copied(getattr(archive._stats, name)) for name in STATS_FIELDS},
    }


def load_archive_state(archive: GridArchive, state: dict[str, Any], representation: Any) -> None:
    """Writes what :func:`archive_state` recorded into ``archive``, just built.

    ``archive`` must have been built with the same parameters as the one recorded (the
    same task's ``descriptor_space.make_archive``); its arrays are overwritten in place
    and its generator, best elite and statistics replaced, so that it then behaves
    exactly as the recorded archive did. ``state`` is not modified and shares no array
    with the archive afterwards.

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        The archive to restore into (its construction parameters are kept).
    state : dict
        What :func:`archive_state` returned, e.g. read back with
        :func:`~qdmod.state_encoding.read_state_file`.
    representation : qdmod.Representation
        Turns the stored JSON of object genomes back into genomes.

    Raises
    ------
    qdmod.state_encoding.StateError
        Naming the first missing or malformed entry, or the first construction
        parameter, field name, shape or dtype of ``state`` that differs from
        ``archive``'s. Nothing of the archive is changed then.
    """
    store = _checked_store(archive)
    if not isinstance(state, dict):
        raise StateError(f"an archive state must be a dict, got {type(state).__name__}")
    missing = [key for key in _ENTRIES if key not in state]
    if missing:
        raise StateError(f"the archive state has no {', '.join(map(repr, missing))}")
    state = _without_dropped_fields(store, state)
    _check_layout(archive, state["layout"])
    props = _checked_props(store, state["props"])
    fields = _checked_fields(store, state["fields"], props["occupied"], representation)
    rng = generator_from_state(state["rng"])
    best = _checked_best_elite(archive, state["best_elite"], representation)
    objective_sum = _checked_number(state["objective_sum"], "objective_sum",
                                    archive.dtypes["objective"])
    stats = _checked_stats(archive, state["stats"], props["n_occupied"])
    # Everything is checked: nothing below raises, so the archive is never half restored.
    for name, array in store._fields.items():
        value = fields[name]
        if isinstance(value, np.ndarray):
            array[...] = value
        else:
            cells, genomes = value
            array[...] = None
            array[cells] = genomes
    store._props["occupied"][...] = props["occupied"]
    store._props["occupied_list"][...] = props["occupied_list"]
    store._props["n_occupied"] = props["n_occupied"]
    store._props["updates"] = props["updates"]
    archive._rng = rng
    archive._best_elite = best
    archive._objective_sum = objective_sum
    archive._stats = stats  # type: ignore[assignment]  # pyribs infers None from __init__


def _without_dropped_fields(store: Any, state: dict[str, Any]) -> dict[str, Any]:
    """``state`` without the saved fields of :data:`DROPPED_FIELDS` the archive lacks.

    They go from the layout, the fields and the best elite, in a shallow copy: ``state``
    itself is not modified. Any other difference of fields is left for
    :func:`_check_layout` to name.
    """
    layout, fields = state["layout"], state["fields"]
    if not isinstance(layout, dict) or not isinstance(layout.get("fields"), dict) or \
            not isinstance(fields, dict):
        return state
    dropped = [name for name in DROPPED_FIELDS
               if name in layout["fields"] and name not in store._fields]
    if not dropped:
        return state
    best = state["best_elite"]
    if isinstance(best, dict):
        best = {k: v for k, v in best.items() if k not in dropped}
    return {**state,
            "layout": {**layout, "fields": {k: v for k, v in layout["fields"].items()
                                            if k not in dropped}},
            "fields": {k: v for k, v in fields.items() if k not in dropped},
            "best_elite": best}


# -- checks ----------------------------------------------------------------------------


def _checked_store(archive: GridArchive) -> Any:
    """The archive's ``ArrayStore``, after checking both hold only known attributes."""
    if type(archive) is not GridArchive:
        raise StateError(f"archive_state handles a ribs.archives.GridArchive, not a "
                         f"{type(archive).__qualname__}")
    unknown = set(vars(archive)) - {*ARCHIVE_ATTRIBUTES, *LAYOUT_ATTRIBUTES}
    store = archive._store
    unknown_store = set(vars(store)) - set(STORE_ATTRIBUTES)
    if unknown or unknown_store:
        names = sorted(unknown) + [f"_store.{name}" for name in sorted(unknown_store)]
        raise StateError(f"the GridArchive has attributes archive_state does not know "
                         f"({', '.join(names)}): this pyribs version stores state a "
                         "checkpoint would miss")
    stats = tuple(f.name for f in dataclasses.fields(ArchiveStats))
    if stats != STATS_FIELDS:
        raise StateError(f"pyribs' ArchiveStats has the fields {stats}, archive_state knows "
                         f"{STATS_FIELDS}")
    if set(store._props) != set(PROPS):
        raise StateError(f"the GridArchive's store has the properties {sorted(store._props)}, "
                         f"archive_state knows {sorted(PROPS)}")
    if store._device is not None or not all(
            type(a) is np.ndarray for a in (*store._fields.values(), store._props["occupied"],
                                            store._props["occupied_list"])):
        raise StateError("archive_state handles an archive of NumPy arrays on no device")
    return store


def _is_genome_field(name: str, array: np.ndarray) -> bool:
    """Whether a store field holds object genomes (stored as their JSON)."""
    return name == "solution" and array.dtype == object


def _layout(archive: GridArchive) -> dict[str, Any]:
    """What construction set: the fields' names, shapes and dtypes, and the parameters."""
    store = archive._store
    return {
        "fields": {name: {"shape": list(array.shape), "dtype": array.dtype.str}
                   for name, array in store._fields.items()},
        **{name.removeprefix("_"): _plain(getattr(archive, name)) for name in _COMPARED},
    }


def _plain(value: Any) -> Any:
    """A construction parameter as JSON-friendly data: arrays to lists, tuples to lists."""
    if isinstance(value, np.ndarray | np.generic):
        return np.asarray(value).tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _check_layout(archive: GridArchive, layout: Any) -> None:
    """Raises a StateError naming the first difference between ``layout`` and archive's."""
    if not isinstance(layout, dict) or not isinstance(layout.get("fields"), dict):
        raise StateError("the archive state's 'layout' must be a dict with 'fields'")
    expected = _layout(archive)
    saved_fields, fields = layout["fields"], expected["fields"]
    if list(saved_fields) != list(fields):
        raise StateError(f"the archive state has the fields {list(saved_fields)}, the "
                         f"archive {list(fields)}")
    for name, desc in fields.items():
        saved = saved_fields[name]
        if not isinstance(saved, dict) or saved.get("shape") != desc["shape"] or \
                saved.get("dtype") != desc["dtype"]:
            raise StateError(f"the archive state's field {name!r} is {_shown(saved)}, the "
                             f"archive's is {_shown(desc)}")
    for name in _COMPARED:
        key = name.removeprefix("_")
        if key not in layout:
            raise StateError(f"the archive state's layout has no {key!r}")
        if not _same_value(layout[key], expected[key]):
            raise StateError(f"the archive state has {key} {layout[key]!r}, the archive "
                             f"{expected[key]!r}")


def _shown(desc: Any) -> str:
    if isinstance(desc, dict):
        return f"shape {desc.get('shape')!r} dtype {desc.get('dtype')!r}"
    return repr(desc)


def _same_value(saved: Any, expected: Any) -> bool:
    """Whether two layout values are equal (lists elementwise; NaN equals NaN)."""
    try:
        a, b = np.asarray(saved), np.asarray(expected)
        return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))
    except (TypeError, ValueError):
        return bool(saved == expected)


def _checked_array(value: Any, where: str, dtype: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` if it is an array of ``dtype`` and ``shape``, else a StateError."""
    if not isinstance(value, np.ndarray) or value.dtype != dtype or value.shape != shape:
        got = (f"dtype {value.dtype} shape {value.shape}" if isinstance(value, np.ndarray)
               else f"a {type(value).__name__}")
        raise StateError(f"the archive state's {where} must be an array of dtype "
                         f"{np.dtype(dtype)} shape {shape}, got {got}")
    return value


def _checked_int(value: Any, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or \
            not low <= value <= high:
        raise StateError(f"the archive state's {where} must be an int in [{low}, {high}], "
                         f"got {value!r}")
    return int(value)


def _checked_props(store: Any, props: Any) -> dict[str, Any]:
    """The saved store properties, checked against the store and against each other."""
    if not isinstance(props, dict) or any(key not in props for key in PROPS):
        raise StateError(f"the archive state's 'props' must be a dict with "
                         f"{', '.join(PROPS)}")
    capacity = int(store._props["capacity"])
    if props["capacity"] != capacity:
        raise StateError(f"the archive state has capacity {props['capacity']!r}, the "
                         f"archive {capacity}")
    occupied = _checked_array(props["occupied"], "props.occupied", np.bool_, (capacity,))
    occupied_list = _checked_array(props["occupied_list"], "props.occupied_list",
                                   store._props["occupied_list"].dtype, (capacity,))
    n = _checked_int(props["n_occupied"], "props.n_occupied", 0, capacity)
    if n != int(occupied.sum()) or not np.array_equal(np.sort(occupied_list[:n]),
                                                      np.flatnonzero(occupied)):
        raise StateError(f"the archive state's props.n_occupied ({n}), props.occupied "
                         f"({int(occupied.sum())} cells) and props.occupied_list disagree")
    updates = props["updates"]
    if not isinstance(updates, list) or len(updates) != len(store._props["updates"]):
        raise StateError(f"the archive state's props.updates must be a list of "
                         f"{len(store._props['updates'])} ints, got {updates!r}")
    updates = [_checked_int(u, "props.updates", 0, 2**63 - 1) for u in updates]
    return {"occupied": occupied, "occupied_list": occupied_list, "n_occupied": n,
            "updates": updates}


def _checked_fields(store: Any, fields: Any, occupied: np.ndarray,
                    representation: Any) -> dict[str, Any]:
    """Each field's saved array, or ``(cells, genomes)`` for object genomes, checked."""
    if not isinstance(fields, dict) or list(fields) != list(store._fields):
        raise StateError(f"the archive state's 'fields' must hold {list(store._fields)}, "
                         f"got {list(fields) if isinstance(fields, dict) else fields!r}")
    out: dict[str, Any] = {}
    for name, array in store._fields.items():
        value = fields[name]
        if not _is_genome_field(name, array):
            out[name] = _checked_array(value, f"field {name!r}", array.dtype, array.shape)
            continue
        if not isinstance(value, dict) or "cells" not in value or "genomes" not in value:
            raise StateError(f"the archive state's field {name!r} must hold 'cells' and "
                             "'genomes'")
        cells = value["cells"]
        if not isinstance(cells, np.ndarray) or cells.dtype.kind not in "iu" or \
                not np.array_equal(cells, np.flatnonzero(occupied)):
            raise StateError(f"the archive state's field {name!r} must hold the genomes of "
                             "the occupied cells ('cells': their indices, in order)")
        try:
            genomes = genomes_from_state(value["genomes"], representation)
        except StateError as exc:
            raise StateError(f"the archive state's field {name!r}: {exc}") from None
        except (TypeError, ValueError, KeyError) as exc:
            raise StateError(f"the archive state's field {name!r} holds a genome that does "
                             f"not load: {type(exc).__name__}: {exc}") from None
        if len(genomes) != len(cells):
            raise StateError(f"the archive state's field {name!r} has {len(genomes)} genomes "
                             f"for {len(cells)} cells")
        out[name] = (cells, genomes)
    return out


def _checked_number(value: Any, where: str, dtype: Any) -> Any:
    """A copy of a saved 0-d array or NumPy scalar of ``dtype`` (as pyribs keeps them)."""
    if not isinstance(value, np.ndarray | np.generic) or value.dtype != dtype or \
            np.ndim(value) != 0:
        raise StateError(f"the archive state's {where} must be a {np.dtype(dtype)} scalar, "
                         f"got {value!r}")
    return _copied(value)


def _best_elite_state(archive: GridArchive, best: dict[str, Any],
                      representation: Any) -> dict[str, Any]:
    """The best elite (one value per field and ``index``), object genomes as JSON."""
    out: dict[str, Any] = {}
    for name, value in best.items():
        if name in archive._store._fields and _is_genome_field(name,
                                                                archive._store._fields[name]):
            one = np.empty(1, dtype=object)
            one[0] = value
            out[name] = genomes_state(one, representation)
        else:
            out[name] = _copied(value)
    return out


def _checked_best_elite(archive: GridArchive, best: Any, representation: Any) -> Any:
    """The saved best elite as the archive keeps it, or None."""
    if best is None:
        return None
    fields = archive._store._fields
    names = [*fields, "index"]
    if not isinstance(best, dict) or set(best) != set(names):
        raise StateError(f"the archive state's 'best_elite' must be None or hold "
                         f"{', '.join(names)}")
    out: dict[str, Any] = {}
    for name in names:
        value = best[name]
        array = fields.get(name)
        if array is not None and _is_genome_field(name, array):
            try:
                genomes = genomes_from_state(value, representation)
            except (TypeError, ValueError, KeyError) as exc:
                raise StateError(f"the archive state's best_elite.{name} does not load: "
                                 f"{type(exc).__name__}: {exc}") from None
            if len(genomes) != 1:
                raise StateError(f"the archive state's best_elite.{name} must hold one "
                                 "genome")
            out[name] = genomes[0]
        elif array is not None and array.dtype == object:
            out[name] = value
        else:
            dtype = archive.dtypes[name]
            shape = () if array is None else array.shape[1:]
            if not isinstance(value, np.ndarray | np.generic) or value.dtype != dtype or \
                    np.shape(value) != shape:
                raise StateError(f"the archive state's best_elite.{name} must be {dtype} of "
                                 f"shape {shape}, got {value!r}")
            out[name] = _copied(value)
    return {name: out[name] for name in best}


def _checked_stats(archive: GridArchive, stats: Any, n_occupied: int) -> ArchiveStats:
    """The saved statistics as an ``ArchiveStats``."""
    names = list(STATS_FIELDS)
    if not isinstance(stats, dict) or set(stats) != set(names):
        raise StateError(f"the archive state's 'stats' must hold {', '.join(names)}")
    if stats["num_elites"] != n_occupied:
        raise StateError(f"the archive state's stats.num_elites ({stats['num_elites']!r}) "
                         f"is not its number of occupied cells ({n_occupied})")
    values: dict[str, Any] = {"num_elites": int(stats["num_elites"])}
    dtype = archive.dtypes["objective"]
    for name in names[1:]:
        value = stats[name]
        values[name] = None if value is None and name in ("obj_max", "obj_mean") else \
            _checked_number(value, f"stats.{name}", dtype)
    return ArchiveStats(**values)


def _copied(value: Any) -> Any:
    """An array copied (NumPy scalars and plain values are immutable)."""
    return value.copy() if isinstance(value, np.ndarray) else value
