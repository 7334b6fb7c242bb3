"""Callbacks: the one interface through which metrics, loggers and viewers see a run."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from qdmod.checks import check_int
from qdmod.individuals import Individuals

if TYPE_CHECKING:
    from qdmod.optimizer import Optimizer
    from qdmod.run.result import Result
    from qdmod.strategies.base import Strategy
    from qdmod.task import Task


class Callback:
    """Hooks called by :class:`~qdmod.optimizer.Optimizer`; override any of them.

    ``on_batch`` receives the evaluated batch (ids, parents, operators, births,
    fitness, descriptors, status) and the metrics row just recorded for it.

    A callback that keeps state across a checkpoint (the lineage recorder, the
    checkpointer) says so with a :attr:`state_key`: a checkpoint then saves its
    :meth:`state`, :meth:`Optimizer.resume <qdmod.Optimizer.resume>` rebuilds it with
    :meth:`from_state`, and reading a checkpoint checks its state with
    :meth:`check_state`. Such a class is registered by its key when it is defined
    (:func:`resumable_callback`), so the Optimizer never names it. Callbacks run in
    ascending :attr:`order`, then in the order they were given.
    """

    #: The key of this callback's state in a checkpoint (None: it keeps none).
    state_key: ClassVar[str | None] = None
    #: Callbacks run in ascending order (stable): the lineage recorder's is 0, the
    #: checkpointer's 10 (a checkpoint then counts the batch just recorded), others 100.
    order: ClassVar[int] = 100

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Registers a subclass that defines a :attr:`state_key` by that key."""
        super().__init_subclass__(**kwargs)
        key = cls.__dict__.get("state_key")
        if key is not None:
            _RESUMABLE[key] = cls

    def on_start(self, optimizer: Optimizer) -> None:
        """Called once, before the first batch of :meth:`Optimizer.run`."""

    def on_batch(self, optimizer: Optimizer, batch: Individuals, metrics: dict[str, Any]) -> None:
        """Called after every told batch."""

    def on_end(self, optimizer: Optimizer, result: Result) -> None:
        """Called once, when :meth:`Optimizer.run` finishes."""

    def on_flush(self, optimizer: Optimizer) -> None:
        """Called before the run's result is read: write out anything still queued."""

    def on_close(self, optimizer: Optimizer) -> None:
        """Called by :meth:`Optimizer.close`: release what the callback holds."""

    def check_run(self, strategy: Strategy, task: Task) -> None:
        """Called as the Optimizer is built, before anything starts.

        Raise ``ValueError`` if a run of ``strategy`` on ``task`` cannot have this
        callback (a checkpointer on a run whose state cannot be saved).
        """

    def config(self, optimizer: Optimizer) -> dict[str, Any]:
        """Entries of the run's ``config.json`` this callback decides (none by default)."""
        return {}

    def state(self, run_dir: Path | None = None) -> dict[str, Any]:
        """What a checkpoint saves to rebuild this callback (needs a :attr:`state_key`)."""
        raise NotImplementedError(f"{type(self).__name__} keeps no state in checkpoints")

    @classmethod
    def from_state(cls, state: dict[str, Any], batches: int,
                   run_dir: Path | None = None) -> Callback:
        """The callback :meth:`state` described, for a run resumed after ``batches``."""
        raise NotImplementedError(f"{cls.__name__} keeps no state in checkpoints")

    @staticmethod
    def check_state(state: dict[str, Any]) -> None:
        """Raises ``ValueError`` naming what a saved :meth:`state` lacks or has wrong."""


#: Callback classes that keep state in checkpoints, by state key (filled as they are
#: defined: see :meth:`Callback.__init_subclass__`).
_RESUMABLE: dict[str, type[Callback]] = {}


def resumable_callback(key: str) -> type[Callback]:
    """The callback class whose checkpoint state is saved under ``key``.

    Raises
    ------
    ValueError
        If no callback class keeps its state under that key.
    """
    if key not in _RESUMABLE:
        raise ValueError(f"it has state for an unknown callback {key!r}")
    return _RESUMABLE[key]


def in_order(callbacks: Iterable[Callback]) -> list[Callback]:
    """``callbacks`` in ascending :attr:`Callback.order`, otherwise as given."""
    return sorted(callbacks, key=lambda callback: callback.order)  # sorted is stable


class ProgressBar(Callback):
    """A tqdm progress bar: evaluations/s, best fitness and coverage."""

    def __init__(self, total: int | None = None, **tqdm_kwargs: Any) -> None:
        self.total = None if total is None else check_int("total", total, 0)
        self.tqdm_kwargs = tqdm_kwargs
        self._bar: Any = None

    def on_start(self, optimizer: Optimizer) -> None:
        """Opens the bar."""
        from tqdm.auto import tqdm

        self._bar = tqdm(
            total=self.total,
            initial=optimizer.evaluations,
            unit="eval",
            unit_scale=True,
            dynamic_ncols=True,
            **self.tqdm_kwargs,
        )
        if optimizer.evaluations == 0:  # a first batch of robots can take a minute
            self._bar.set_postfix_str("evaluating the first batch", refresh=True)

    def on_batch(self, optimizer: Optimizer, batch: Individuals, metrics: dict[str, Any]) -> None:
        """Advances the bar by the batch and shows its best fitness and coverage.

        The figures are those of the batch just told (set before the bar redraws, so
        they are never a batch late). A last batch past the budget raises the total
        instead of overflowing it.
        """
        if self._bar is not None:
            if self._bar.total is not None and self._bar.n + len(batch) > self._bar.total:
                self._bar.total = self._bar.n + len(batch)
            self._bar.set_postfix(
                best=f"{metrics['best_fitness']:.4g}",
                coverage=f"{metrics['coverage']:.3f}",
                refresh=False,
            )
            self._bar.update(len(batch))

    def on_end(self, optimizer: Optimizer, result: Result) -> None:
        """Closes the bar."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
