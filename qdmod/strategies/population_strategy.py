"""The base of population-based strategies: population, projection, all-time archive.

The population is what selection kept; its projection into the grid is what the metrics
measure; the all-time archive holds the best of every individual evaluated, per cell.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ribs.archives import GridArchive

from qdmod.descriptor_space import archive_fields
from qdmod.errors import CallOrderError
from qdmod.individuals import Individuals
from qdmod.state_encoding import (
    StateError,
    genomes_from_state,
    genomes_state,
    individuals_from_state,
    individuals_state,
)
from qdmod.strategies.archive_state import archive_state, load_archive_state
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

    Two archives over the grid, named apart: :attr:`population_archive` (the same
    object as :attr:`archive`, which the metrics measure) holds the *current
    population*, so its coverage can fall as selection drops individuals;
    :attr:`all_time_archive` holds the best of *every individual evaluated* so far in
    each cell, as a MAP-Elites archive would, so it never loses a cell.

    Subclasses call :meth:`_bind` in :meth:`setup`, :meth:`_require_setup` before using
    the task, :meth:`_remember` with every evaluated batch they are told, and
    :meth:`_set_population` whenever the population changes.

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
    #: :attr:`all_time_archive` (None until the first :meth:`_remember`).
    _all_time: GridArchive | None = None

    def _bind(self, task: Task) -> None:
        """Binds ``task`` with no population yet; called by :meth:`setup`."""
        self._task = task
        self._population = None
        self._projection = None
        self._all_time = None

    def _empty_archive(self) -> GridArchive:
        task = self._require_setup()
        representation = task.representation
        return task.descriptor_space.make_archive(representation.solution_dim,
                                                  representation.solution_dtype)

    def _remember(self, batch: Individuals) -> None:
        """Adds an evaluated batch's ok rows to :attr:`all_time_archive`."""
        if self._all_time is None:
            self._all_time = self._empty_archive()
        assert batch.fitness is not None and batch.descriptors is not None  # evaluated
        finite = np.isfinite(batch.fitness) & np.isfinite(batch.descriptors).all(axis=1)
        ok = batch.take(batch.ok & finite)
        if len(ok):
            assert ok.fitness is not None and ok.descriptors is not None
            self._all_time.add(ok.genomes, ok.fitness, ok.descriptors, **archive_fields(ok))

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

    @property
    def population_archive(self) -> GridArchive:
        """The current population projected into the grid: the same object as :attr:`archive`.

        Its coverage and QD-score are those of the population now, not of everything
        the run found (:attr:`all_time_archive`).
        """
        return self.archive

    @property
    def all_time_archive(self) -> GridArchive:
        """Every individual evaluated so far, the best per cell (a MAP-Elites archive).

        Failed individuals are left out; empty before the first :meth:`tell`. Kept
        across checkpoints; a checkpoint of an earlier qdmod, which did not hold it,
        resumes with the population it recorded. Treat it as read-only (``qdmod.Result``
        holds a copy).

        Raises
        ------
        RuntimeError
            Before :meth:`setup`.
        """
        self._require_setup()
        if self._all_time is None:
            self._all_time = self._empty_archive()
        return self._all_time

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
            "all_time": None if self._all_time is None
            else archive_state(self._all_time, representation),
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
        self._all_time = None
        if state.get("all_time") is not None:
            archive = self._empty_archive()
            try:
                load_archive_state(archive, state["all_time"], representation)
            except StateError as exc:
                raise StateError(f"the {self.name} state's 'all_time': {exc}") from None
            self._all_time = archive
        elif self._population is not None:  # a checkpoint of an earlier qdmod
            self._remember(self._population)

    def __getstate__(self) -> dict[str, Any]:
        """The state to pickle (checkpoints): all but the projection, which is rebuilt."""
        state = self.__dict__.copy()
        state.pop("_projection", None)
        return state
