"""Checks of the Optimizer's arguments: each bad one is a clear error naming it."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from qdmod.callbacks import Callback
from qdmod.checks import check_int
from qdmod.cores import warn_if_more_workers_than_cores
from qdmod.individuals import object_array
from qdmod.task import Task


def genome_batch(task: Task, genomes: Sequence[Any] | np.ndarray) -> np.ndarray:
    """``genomes`` as the ``(n, ...)`` batch array of the task's representation."""
    if isinstance(genomes, np.ndarray):
        return genomes
    if np.dtype(task.representation.solution_dtype) == np.dtype(object):
        return object_array(list(genomes))
    return np.asarray(list(genomes), dtype=task.representation.solution_dtype)


def check_callbacks(callbacks: Any) -> list[Callback]:
    """``callbacks`` as a list, each with the three hooks of :class:`Callback`."""
    if isinstance(callbacks, str | bytes | Callback) or not isinstance(callbacks, Iterable):
        raise TypeError(f"callbacks must be an iterable of qdmod.Callback, got {callbacks!r}")
    out = list(callbacks)
    for callback in out:
        if not all(callable(getattr(callback, hook, None))
                   for hook in ("on_start", "on_batch", "on_end")):
            raise TypeError(f"callbacks must be qdmod.Callback objects (with on_start, "
                            f"on_batch and on_end), got {callback!r}")
    return out


def check_genomes(task: Task, genomes: Any) -> np.ndarray:
    """``initial_genomes`` as a batch array of the task's representation, or a clear error.

    Only the container is checked (a sequence or array of at least one genome, of the
    representation's shape for real vectors); a broken genome inside it is evaluated
    and recorded as failed like any other.
    """
    sized = hasattr(genomes, "__len__") and hasattr(genomes, "__iter__")
    if isinstance(genomes, str | bytes | dict) or not sized:
        raise TypeError(f"initial_genomes must be a sequence or array of genomes, "
                        f"got {type(genomes).__name__}")
    if len(genomes) == 0:
        raise ValueError("initial_genomes must hold at least one genome, got none")
    try:
        batch = genome_batch(task, genomes)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"initial_genomes are not genomes of {task!r}: {exc}") from None
    dim = task.representation.solution_dim
    if isinstance(dim, int) and np.dtype(task.representation.solution_dtype) != object \
            and (batch.ndim != 2 or batch.shape[1] != dim):
        raise ValueError(f"initial_genomes must have shape (n, {dim}) for {task!r}, "
                         f"got {batch.shape}")
    return batch


def check_arguments(
    task: Any,
    seed: Any,
    workers: Any,
    strategy_params: Any,
    run_dir: Any,
    lineage: Any,
    lineage_genomes: Any,
    checkpoint_every: Any,
    executor: Any = None,
) -> None:
    """Raises the ``TypeError`` or ``ValueError`` naming the first bad Optimizer argument.

    The arguments are those of :class:`~qdmod.Optimizer`; callbacks and initial genomes
    are checked apart. More local ``workers`` than usable cores is a warning
    (:func:`check_workers`).
    """
    if not isinstance(task, Task):
        raise TypeError(f"task must be a qdmod.Task, got {task!r}")
    if seed is not None:
        check_int("seed", seed, 0)
    check_workers(workers, executor)
    if strategy_params is not None and not (
            isinstance(strategy_params, dict)
            and all(isinstance(k, str) for k in strategy_params)):
        raise TypeError(f"strategy_params must be a dict of parameter name to value, "
                        f"got {strategy_params!r}")
    check_run_dir(run_dir, optional=True)
    if not isinstance(lineage, bool | str | os.PathLike):
        raise TypeError(f"lineage must be a bool or a path, got {lineage!r}")
    if lineage_genomes is not None and not isinstance(lineage_genomes, bool):
        raise TypeError(f"lineage_genomes must be a bool or None, got {lineage_genomes!r}")
    if checkpoint_every is not None:
        check_int("checkpoint_every", checkpoint_every, 1)
        if run_dir is None:
            raise ValueError("checkpoint_every needs a run_dir to write checkpoints to")


def check_workers(workers: Any, executor: Any = None, warn: bool = True) -> None:
    """Raises unless ``workers`` is a positive integer; warns if it exceeds the cores.

    ``TypeError`` unless it is an integer (not a bool), ``ValueError`` unless it is
    positive. Without an ``executor`` (local worker processes) and with ``warn``, more
    workers than the process's usable cores is a ``UserWarning``
    (:func:`qdmod.cores.warn_if_more_workers_than_cores`); with an executor, ``workers``
    is only a hint of how many chunks a batch is cut into, and is not compared with the
    cores.
    """
    check_int("workers", workers, 1)
    if warn and executor is None:
        warn_if_more_workers_than_cores(workers)


def check_run_dir(run_dir: Any, optional: bool = False) -> None:
    """Raises ``TypeError`` unless ``run_dir`` is a path (or None, if ``optional``)."""
    if optional and run_dir is None:
        return
    if not isinstance(run_dir, str | os.PathLike):
        kind = "a path (str or os.PathLike)" + (" or None" if optional else "")
        raise TypeError(f"run_dir must be {kind}, got {run_dir!r}")


#: The largest budget (``evaluations``) a run takes: 2**53. A run's individual ids
#: count its evaluations (up to the budget plus one batch); below 2**53 they stay exact
#: in the lineage's int64 ids and in a CSV column that pandas reads as float64 (an id
#: column with an empty cell). At a million evaluations a second, 2**53 is 285 years.
MAX_EVALUATIONS = 2**53


def check_evaluations(evaluations: Any) -> int:
    """``evaluations`` as an int if it is a positive integer up to :data:`MAX_EVALUATIONS`.

    A bool or a float is a ``TypeError``, an integer below 1 or above
    :data:`MAX_EVALUATIONS` a ``ValueError``.
    """
    value = check_int("evaluations", evaluations, 1)
    if value > MAX_EVALUATIONS:
        raise ValueError(f"evaluations must be at most {MAX_EVALUATIONS} (2**53, so that "
                         f"every individual id stays exact), got {value}")
    return value
