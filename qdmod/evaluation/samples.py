"""A task with several samples per evaluation, seen one sample per row.

A robust fitness simulates each genome several times (``task.samples``, e.g. the robot
task's median over jittered starts). Spread over workers genome by genome, a batch
would wait for the last genome's ``k`` simulations on one worker; :class:`SampleRows`
lets the :class:`~qdmod.evaluation.evaluator.Evaluator` spread the ``n * k`` samples
instead and join them with the task's ``combine_samples`` in the main process.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qdmod.task import Evaluations, Task


def sample_rows(genomes: np.ndarray, samples: int) -> np.ndarray:
    """``(n * samples,)`` object array of ``(genome, sample)`` pairs, genome-major."""
    rows = np.empty(len(genomes) * samples, dtype=object)
    rows[:] = [(genome, j) for genome in genomes for j in range(samples)]
    return rows


class SampleRows(Task):
    """``task`` evaluating ``(genome, sample)`` rows (:func:`sample_rows`) one sample each.

    What a worker is sent in place of the task, so that failure isolation, chunking and
    timing work on samples exactly as they do on genomes.

    Parameters
    ----------
    task : Task
        A task with ``samples > 1`` implementing
        :meth:`~qdmod.task.Task.evaluate_samples`.
    """

    def __init__(self, task: Task) -> None:
        self.task = task
        self.name = f"{task.name}/samples"
        self.representation = task.representation
        self.descriptor_space = task.descriptor_space

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Evaluates each ``(genome, sample)`` row with the task's ``evaluate_samples``."""
        inner = np.empty(len(genomes), dtype=object)
        inner[:] = [row[0] for row in genomes]
        which = np.array([row[1] for row in genomes], dtype=np.int64)
        return self.task.evaluate_samples(inner, which)

    def close(self) -> None:
        """Closes the task's state (a worker evicting it calls this)."""
        close: Any = getattr(self.task, "close", None)
        if callable(close):
            close()

    def __repr__(self) -> str:
        """``SampleRows(<the task>)``."""
        return f"SampleRows({self.task!r})"
