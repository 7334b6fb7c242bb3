"""The callback that writes a run's checkpoint every few batches and at the end."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from qdmod.callbacks import Callback
from qdmod.checks import check_int, is_integer
from qdmod.individuals import Individuals

if TYPE_CHECKING:
    from qdmod.optimizer import Optimizer
    from qdmod.run.result import Result
    from qdmod.strategies.base import Strategy
    from qdmod.task import Task


class Checkpointer(Callback):
    """Writes a checkpoint every ``every`` batches and when the run ends.

    It calls :meth:`Optimizer.checkpoint <qdmod.Optimizer.checkpoint>` every ``every``
    batches and when :meth:`~qdmod.Optimizer.run` ends; :meth:`Optimizer.resume
    <qdmod.Optimizer.resume>` continues from the latest.

    The Optimizer makes one from ``checkpoint_every=``; its :attr:`order` places it
    after the lineage recorder (a checkpoint counts the batch just recorded) and before
    the user's callbacks. It needs the Optimizer's ``run_dir``.

    Parameters
    ----------
    every : int
        Batches between two checkpoints (>= 1).
    """

    #: The key of this callback's state in a checkpoint's ``callbacks``.
    state_key = "checkpointer"
    order = 10

    def __init__(self, every: int) -> None:
        self.every = check_int("checkpoint every", every, 1)

    def state(self, run_dir: object = None) -> dict[str, Any]:
        """What a checkpoint needs to go on checkpointing (see :meth:`from_state`)."""
        return {"every": self.every}

    @classmethod
    def from_state(cls, state: dict[str, Any], batches: int,
                   run_dir: object = None) -> Checkpointer:
        """The checkpointer that :meth:`state` described.

        Raises
        ------
        ValueError
            If its period is not an integer >= 1.
        """
        cls.check_state(state)
        return cls(state["every"])

    @staticmethod
    def check_state(state: dict[str, Any]) -> None:
        """Raises ``ValueError`` unless ``state`` holds a period that is an int >= 1."""
        every: Any = state.get("every")
        if not is_integer(every) or every < 1:
            raise ValueError(f"its 'checkpoint_every' must be >= 1, got {every!r}")

    def check_run(self, strategy: Strategy, task: Task) -> None:
        """Raises ``ValueError`` if the run's state cannot be saved in a checkpoint."""
        from qdmod.run.state import checkpoint_problem

        problem = checkpoint_problem(strategy, task)
        if problem is not None:
            raise ValueError(f"this run cannot be checkpointed: {problem}")

    def config(self, optimizer: Optimizer) -> dict[str, Any]:
        """``checkpoint_every`` in the run's config."""
        return {"checkpoint_every": self.every}

    def on_batch(self, optimizer: Optimizer, batch: Individuals, metrics: dict[str, Any]) -> None:
        """Checkpoints after every ``every``-th batch of the run."""
        if optimizer.batches % self.every == 0:
            optimizer.checkpoint()

    def on_end(self, optimizer: Optimizer, result: Result) -> None:
        """Checkpoints the finished run."""
        optimizer.checkpoint()

    def __repr__(self) -> str:
        """The checkpointer as its constructor call, ``Checkpointer(every=K)``."""
        return f"Checkpointer(every={self.every})"
