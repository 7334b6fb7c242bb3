"""The base of population-based strategies: their population and its projected archive."""

from __future__ import annotations

from typing import Any

from ribs.archives import GridArchive

from qdmod.errors import CallOrderError
from qdmod.individuals import Individuals
from qdmod.run.state_encoding import (
    StateError,
    genomes_from_state,
    genomes_state,
    individuals_from_state,
    individuals_state,
)
from qdmod.strategies.base import Strategy
from qdmod.strategies.projection import project_population
from qdmod.task import Task

__all__ = ["PopulationStrategy"]


class PopulationStrategy(Strategy):
    """A strategy whose members survive selection or are removed (the GA, NSGA-II).

    It keeps the task it was set up with and its current population, and offers that
    population to the metrics as :attr:`archive`: projected into the task's grid, built
    once after each change of the population (on the first read after :meth:`tell`,
    after :meth:`setup` and after a checkpoint is loaded) and the same object on every
    read until the next change.

    Subclasses call :meth:`_bind` in :meth:`setup`, :meth:`_require_setup` before using
    the task, and :meth:`_set_population` whenever the population changes.

    Parameters
    ----------
    batch_size : int
        Individuals per batch after the first.
    init_size : int
        Individuals in the first batch, and in the population.
    """

    membership = "population"
    #: The task of the last :meth:`setup` (None before it).
    _task: Task | None = None
    #: The current population as evaluated rows (None before the first :meth:`tell`).
    _population: Individuals | None = None
    #: :attr:`archive` as last built, None until it is read after a change.
    _projection: GridArchive | None = None

    def _bind(self, task: Task) -> None:
        """Binds ``task`` with no population yet; called by :meth:`setup`."""
        self._task = task
        self._population = None
        self._projection = None

    def _require_setup(self) -> Task:
        """The bound task; raises ``RuntimeError`` before :meth:`setup`."""
        if self._task is None:
            raise CallOrderError(f"call {type(self).__name__}.setup(task, seed) first")
        return self._task

    def _set_population(self, population: Individuals | None) -> None:
        """Makes ``population`` the current one; :attr:`archive` is rebuilt on next read."""
        self._population = population
        self._projection = None

    @property
    def archive(self) -> GridArchive:
        """The current population projected into the task's grid (best per cell).

        Failed individuals are left out; empty before the first :meth:`tell`. The
        archive is shared between reads until the population changes: treat it as
        read-only (``qdmod.Result`` holds a copy).

        Raises
        ------
        RuntimeError
            Before :meth:`setup`.
        """
        task = self._require_setup()
        if self._projection is None:
            space, representation = task.descriptor_space, task.representation
            if self._population is None:
                self._projection = space.make_archive(
                    representation.solution_dim, representation.solution_dtype
                )
            else:
                self._projection = project_population(self._population, space, representation)
        return self._projection

    def _require_between_batches(self) -> Task:
        """The bound task; ``RuntimeError`` before :meth:`setup` or with a batch asked.

        A state (:meth:`state_dict`) is taken between two batches only.
        """
        task = self._require_setup()
        if getattr(self, "_pending", None) is not None:
            raise CallOrderError(f"the {self.name} state is taken between batches, not with one "
                               "asked")
        return task

    def _population_state(self) -> dict[str, Any]:
        """The population and any seeded genomes, as data (part of :meth:`state_dict`)."""
        task = self._require_setup()
        representation = task.representation
        return {
            "population": None if self._population is None
            else individuals_state(self._population, representation),
            "initial_genomes": None if self._initial_genomes is None
            else genomes_state(self._initial_genomes, representation),
        }

    def _load_population_state(self, state: dict[str, Any]) -> None:
        """Restores what :meth:`_population_state` recorded (part of :meth:`load_state_dict`)."""
        task = self._require_setup()
        representation = task.representation
        for key in ("population", "initial_genomes"):
            if key not in state:
                raise StateError(f"{self.name} state has no {key!r}")
        population, seeds = state["population"], state["initial_genomes"]
        self._set_population(None if population is None
                             else individuals_from_state(population, representation))
        self._initial_genomes = None if seeds is None else genomes_from_state(seeds,
                                                                              representation)

    def __getstate__(self) -> dict[str, Any]:
        """The state to pickle (checkpoints): all but the projection, which is rebuilt."""
        state = self.__dict__.copy()
        state.pop("_projection", None)
        return state
