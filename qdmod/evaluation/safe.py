"""Evaluation that never lets one bad genome take the batch (or the run) down."""

from __future__ import annotations

import traceback

import numpy as np

from qdmod.evaluation.validate import failed_evaluations, validate_evaluations
from qdmod.task import Evaluations, Task, concat_evaluations


def _error_text(exc: BaseException) -> str:
    last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    where = f" (at {last[0].filename}:{last[0].lineno})" if last else ""
    return f"{type(exc).__name__}: {exc}{where}"


def evaluate_safely(task: Task, genomes: np.ndarray) -> Evaluations:
    """Evaluates a batch; a genome whose evaluation raises is recorded as failed.

    The whole batch goes to ``task.evaluate`` first (fast path for vectorised tasks).
    If that raises, each genome is evaluated alone, so only the genomes that really
    fail are marked failed, with the exception's type, message and location; the
    others keep their ``info`` (the failed ones get NaN in its columns).
    """
    n, d = len(genomes), task.descriptor_space.dim
    try:
        return validate_evaluations(task.evaluate(genomes), n, d)
    except Exception as exc:
        if n == 1:
            return failed_evaluations(1, d, _error_text(exc))
    return concat_evaluations([evaluate_safely(task, genomes[i : i + 1]) for i in range(n)])
