"""Callbacks: the one interface through which metrics, loggers and viewers see a run."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from qdmod.checks import check_int
from qdmod.individuals import Individuals

if TYPE_CHECKING:
    from qdmod.optimizer import Optimizer
    from qdmod.result import Result


class Callback:
    """Hooks called by :class:`~qdmod.optimizer.Optimizer`; override any of them.

    ``on_batch`` receives the evaluated batch (ids, parents, operators, births,
    fitness, descriptors, status) and the metrics row just recorded for it.
    """

    def on_start(self, optimizer: Optimizer) -> None:
        """Called once, before the first batch of :meth:`Optimizer.run`."""

    def on_batch(self, optimizer: Optimizer, batch: Individuals, metrics: dict[str, Any]) -> None:
        """Called after every told batch."""

    def on_end(self, optimizer: Optimizer, result: Result) -> None:
        """Called once, when :meth:`Optimizer.run` finishes."""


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
