"""Checks of what a task returned: shapes, finiteness, status; failures become rows."""

from __future__ import annotations

import numpy as np

from qdmod.individuals import FAILED, OK, filled
from qdmod.task import Evaluations

STATUSES = frozenset({OK, FAILED, "unstable"})


def failed_evaluations(n: int, descriptor_dim: int, error: str) -> Evaluations:
    """``n`` failed rows, all carrying ``error``."""
    return Evaluations(
        fitness=np.full(n, np.nan),
        descriptors=np.full((n, descriptor_dim), np.nan),
        status=np.full(n, FAILED, dtype=object),
        errors=np.full(n, error, dtype=object),
    )


def validate_evaluations(result: Evaluations, n: int, descriptor_dim: int) -> Evaluations:
    """Normalises a task's output for ``n`` genomes into a complete :class:`Evaluations`.

    Shape errors raise ``ValueError`` (a broken task, not a broken genome). Rows whose
    fitness or descriptors are NaN or infinite are marked failed with a message naming
    the bad value; rows a task marked failed or unstable get NaN fitness and descriptors
    so that no bogus value can reach an archive.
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
        return Evaluations(fitness, descriptors, status, errors)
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
    return Evaluations(fitness, descriptors, status, errors)
