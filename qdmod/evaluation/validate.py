"""Checks of what a task returned: shapes, finiteness, status; failures become rows."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from qdmod.individuals import FAILED, OK, filled
from qdmod.task import Evaluations

STATUSES = frozenset({OK, FAILED, "unstable"})


def failed_evaluations(n: int, descriptor_dim: int, error: str) -> Evaluations:
    """``n`` failed rows, all carrying ``error``.

    They have no ``info``: concatenated with rows that have some
    (:func:`qdmod.task.concat_evaluations`), they get NaN in every column.
    """
    return Evaluations(
        fitness=np.full(n, np.nan),
        descriptors=np.full((n, descriptor_dim), np.nan),
        status=np.full(n, FAILED, dtype=object),
        errors=np.full(n, error, dtype=object),
    )


def validate_info(info: Any, n: int) -> dict[str, np.ndarray] | None:
    """A task's ``info`` for ``n`` rows, checked: float64 columns of ``n`` rows, or None.

    Parameters
    ----------
    info : mapping of str to array-like, or None
        Each column ``(n,)`` or ``(n, k)``, of numbers (bool, int or float; NaN and
        infinities are kept as they are).
    n : int
        The rows of the batch.

    Returns
    -------
    dict or None
        Name -> a float64 copy of the column, in the given order; None for None or an
        empty mapping.

    Raises
    ------
    ValueError
        If ``info`` is not a mapping, or a column is not named by a str, is not numeric,
        or is not of shape ``(n,)`` or ``(n, k)`` (naming the column).
    """
    if info is None:
        return None
    if not isinstance(info, Mapping):
        raise ValueError(f"task returned info of type {type(info).__name__}, expected a "
                         "dict of column name -> array")
    checked: dict[str, np.ndarray] = {}
    for name, values in info.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"task returned an info column named {name!r}; names must be "
                             "non-empty str")
        column = np.asarray(values)
        if column.dtype.kind not in "biuf":
            raise ValueError(f"task returned info column {name!r} of dtype {column.dtype}, "
                             "expected numbers")
        if column.ndim not in (1, 2) or column.shape[0] != n:
            raise ValueError(f"task returned info column {name!r} of shape {column.shape}, "
                             f"expected ({n},) or ({n}, k)")
        checked[name] = np.array(column, dtype=np.float64)
    return checked or None


def validate_evaluations(result: Evaluations, n: int, descriptor_dim: int) -> Evaluations:
    """Normalises a task's output for ``n`` genomes into a complete :class:`Evaluations`.

    Shape errors raise ``ValueError`` (a broken task, not a broken genome). Rows whose
    fitness or descriptors are NaN or infinite are marked failed with a message naming
    the bad value; rows a task marked failed or unstable get NaN fitness and descriptors
    so that no bogus value can reach an archive. ``info`` is checked by
    :func:`validate_info`; every row keeps its values, failed or not.
    """
    fitness = np.asarray(result.fitness, dtype=np.float64).reshape(-1)
    descriptors = np.asarray(result.descriptors, dtype=np.float64)
    if fitness.shape != (n,):
        raise ValueError(f"task returned {fitness.shape[0]} fitness values for {n} genomes")
    if descriptors.shape != (n, descriptor_dim):
        raise ValueError(
            f"task returned descriptors of shape {descriptors.shape}, "
            f"expected ({n}, {descriptor_dim})"
        )
    info = validate_info(result.info, n)
    if result.status is None:
        status = filled(n, OK)
    else:
        status = np.asarray(result.status, dtype=object).copy()
        unknown = set(status) - STATUSES
        if unknown:
            raise ValueError(f"task returned unknown statuses {sorted(unknown)}")
    errors = (
        np.empty(n, dtype=object)  # all None
        if result.errors is None
        else np.asarray(result.errors, dtype=object).copy()
    )
    finite = np.isfinite(fitness).all() and np.isfinite(descriptors).all()
    if finite and result.status is None:  # the usual case: every row ok, nothing to mark
        return Evaluations(fitness, descriptors, status, errors, info)
    bad_fitness = ~np.isfinite(fitness)
    bad_descriptors = ~np.isfinite(descriptors).all(axis=1)
    for i in np.flatnonzero((bad_fitness | bad_descriptors) & (status == OK)):
        problem = (
            f"fitness is {fitness[i]}"
            if bad_fitness[i]
            else f"descriptors are not finite: {descriptors[i].tolist()}"
        )
        status[i] = FAILED
        errors[i] = f"evaluation returned a non-finite value: {problem}"
    not_ok = status != OK
    if not_ok.any():
        fitness = fitness.copy()
        descriptors = descriptors.copy()
        fitness[not_ok] = np.nan
        descriptors[not_ok] = np.nan
    return Evaluations(fitness, descriptors, status, errors, info)
