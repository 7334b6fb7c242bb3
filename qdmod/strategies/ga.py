"""The paper's single-objective GA (SOFO): generational, tournament selection, elitism.

Selection uses DEAP's tools (``deap.tools.selTournament`` and ``deap.tools.selBest``
on ``deap.base.Fitness`` objects), but neither DEAP's global ``creator`` registry nor
the global :mod:`random` module: the strategy keeps its own ``random.Random``, seeded
from the run's seed, and swaps it into :mod:`random` only for the duration of each DEAP
call (see :func:`swapped_global_random`). Genome variation goes only through the task's
representation, with a ``numpy.random.Generator`` derived from the same seed.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from contextlib import contextmanager
from numbers import Real
from typing import Any

import numpy as np
from deap import base, tools

from qdmod.checks import check_int
from qdmod.errors import CallOrderError
from qdmod.individuals import NO_PARENT, Individuals
from qdmod.state_encoding import StateError, generator_from_state, generator_state
from qdmod.strategies.population_strategy import PopulationStrategy
from qdmod.strategies.registry import register_strategy
from qdmod.task import Task

__all__ = ["GA", "swapped_global_random"]


@contextmanager
def swapped_global_random(state: random.Random) -> Iterator[None]:
    """Runs a block with ``state`` as the global :mod:`random` generator.

    On entry the caller's global state is saved and ``state`` is copied into the
    global generator; on exit (also on an exception) the advanced global state is
    copied back into ``state`` and the caller's global state is restored. Code in the
    block that draws from :mod:`random` (as DEAP's selection operators do) therefore
    draws from ``state``'s stream, and the caller never sees a difference.

    Not thread-safe: another thread drawing from :mod:`random` during the block would
    draw from, and advance, ``state``'s stream.

    Parameters
    ----------
    state : random.Random
        The private generator to run the block with; it is advanced in place.
    """
    saved = random.getstate()
    random.setstate(state.getstate())
    try:
        yield
    finally:
        state.setstate(random.getstate())
        random.setstate(saved)


class _Fitness(base.Fitness):
    """Single-objective maximisation, defined here instead of in ``deap.creator``."""

    weights = (1.0,)


class _Member:
    """What DEAP's selection operators see of a row: its fitness and its row index."""

    __slots__ = ("fitness", "row")

    def __init__(self, row: int, fitness: float) -> None:
        self.row = row
        self.fitness = _Fitness((fitness,))


def _members(fitness: np.ndarray) -> list[_Member]:
    return [_Member(row, float(value)) for row, value in enumerate(fitness)]


def _selection_fitness(batch: Individuals) -> np.ndarray:
    """``(n,)`` fitness used for ranking: -inf wherever the evaluation did not succeed."""
    fitness = np.asarray(batch.fitness, dtype=np.float64)
    usable = batch.ok & ~np.isnan(fitness)
    return np.where(usable, fitness, -np.inf)


@register_strategy("ga", aliases=("sofo",))
class GA(PopulationStrategy):
    """Generational (mu, lambda) genetic algorithm with elitism, as SOFO in the paper.

    The first :meth:`ask` returns ``init_size`` (mu) random genomes (operator
    ``"init"``, no parents); once they are told they are the population. Every later
    :meth:`ask` returns exactly ``batch_size`` (lambda) offspring of the population.
    Each offspring is made independently:

    - with probability ``p_crossover``, two parents ``a`` and ``b`` are chosen by
      tournament, crossed with ``task.representation.crossover`` and the child is
      mutated with ``task.representation.mutate``: operator ``"crossover"``, parents
      ``(a, b)``;
    - otherwise one parent ``p`` is chosen by tournament and mutated: operator
      ``"mutation"``, parents ``(p, -1)``.

    A tournament draws ``tournament_size`` members of the population uniformly with
    replacement and keeps the fittest (``deap.tools.selTournament``; ties go to the
    first drawn). Unchanged clones are never returned, so every batch is full.

    Replacement, when the offspring are told, is generational and elitist. The next
    population, of size mu, is, in this order:

    1. the ``elitism`` best members of the current population whose evaluation
       succeeded (all of them if fewer succeeded);
    2. the best of the lambda offspring, as many as needed to fill the remaining
       ``mu - n_elites`` places;
    3. only if the offspring are too few for that (possible only when fewer than
       ``elitism`` members succeeded and lambda < mu), the best remaining members
       of the current population.

    Every other member of the current population is discarded, even one fitter than
    the offspring kept: with ``elitism=0`` this is a pure (mu, lambda) GA. Rankings
    use ``deap.tools.selBest`` and are stable, so equal fitness keeps the earlier row.

    Failed evaluations (``status != "ok"``, or a NaN fitness) count as fitness
    ``-inf`` in tournaments and rankings, whatever fitness value they carry: they lose
    every tournament against a successful member, are never elites and never enter
    :attr:`archive`.

    Parameters
    ----------
    batch_size : int
        lambda, the number of offspring per generation; at least
        ``init_size - elitism``.
    init_size : int
        mu, the size of the initial and of every later population.
    tournament_size : int
        Members drawn per tournament (1 means parents are chosen uniformly).
    elitism : int
        Members of the population carried over unchanged, between 0 and
        ``init_size``.
    p_crossover : float
        Probability, per offspring, of crossover (followed by mutation) rather than
        mutation alone, in ``[0, 1]``.

    Notes
    -----
    All randomness derives from the seed given to :meth:`setup`: a
    ``numpy.random.Generator`` for the crossover draws and the representation, and a
    private ``random.Random`` for DEAP's tournaments. DEAP is only called inside
    :func:`swapped_global_random`, so a run does not depend on, and does not change,
    the state of the global :mod:`random` module.
    """

    def __init__(
        self,
        *,
        batch_size: int = 200,
        init_size: int = 200,
        tournament_size: int = 2,
        elitism: int = 10,
        p_crossover: float = 0.2,
    ) -> None:
        super().__init__(batch_size=batch_size, init_size=init_size)
        self.tournament_size = tournament_size
        self.elitism = elitism
        self.p_crossover = p_crossover
        self._rng: np.random.Generator | None = None
        self._random: random.Random | None = None
        self._pending: Individuals | None = None

    def _validate(self) -> None:
        """Checks every parameter, raising an error that names the bad one.

        The error is a ``TypeError`` (a wrong type) or a ``ValueError`` (a wrong value).
        """
        super()._validate()
        check_int("tournament_size", self.tournament_size, 1)
        check_int("elitism", self.elitism, 0)
        if self.elitism > self.init_size:
            raise ValueError(
                f"elitism must be an integer between 0 and init_size={self.init_size}, "
                f"got {self.elitism!r}"
            )
        if self.batch_size < self.init_size - self.elitism:
            raise ValueError(
                f"batch_size must be at least init_size - elitism = "
                f"{self.init_size - self.elitism} to refill the population, "
                f"got {self.batch_size!r}"
            )
        p = self.p_crossover
        if isinstance(p, bool) or not isinstance(p, Real) or not 0.0 <= p <= 1.0:
            raise ValueError(f"p_crossover must be a probability in [0, 1], got {p!r}")

    def fit_initial_population(self, budget: int) -> None:
        """Shrinks the initial population to ``budget``, and the elite to at most that."""
        super().fit_initial_population(budget)
        self.elitism = min(self.elitism, self.init_size)

    def setup(self, task: Task, seed: np.random.SeedSequence) -> None:
        """Validates the parameters, binds ``task`` and seeds every generator from ``seed``.

        Parameters
        ----------
        task : Task
            The task whose representation varies the genomes and whose descriptor
            space the :attr:`archive` covers.
        seed : numpy.random.SeedSequence
            Root of all randomness. It is read, never spawned from, so the same
            ``SeedSequence`` (object or value) always gives the same run.
        """
        self._validate()
        if not isinstance(seed, np.random.SeedSequence):
            raise TypeError(f"seed must be a numpy.random.SeedSequence, got {seed!r}")
        # Two independent streams, derived without mutating ``seed``.
        words = seed.generate_state(8)
        numpy_seed, python_seed = (
            np.random.SeedSequence(words, spawn_key=(k,)) for k in range(2)
        )
        self._bind(task)
        self._rng = np.random.default_rng(numpy_seed)
        self._random = random.Random(
            int.from_bytes(python_seed.generate_state(8).tobytes(), "little")
        )
        self._pending = None

    def ask(self) -> Individuals:
        """The next batch: ``init_size`` random genomes first, then ``batch_size`` offspring.

        Returns
        -------
        Individuals
            Genomes, parents and operators; ids, births and evaluations are left
            to the caller.

        Raises
        ------
        RuntimeError
            If :meth:`setup` was not called, or the previous batch was not told.
        """
        task = self._require_setup()
        if self._pending is not None:
            raise CallOrderError(
                f"ask() called twice: tell() the batch of {len(self._pending)} "
                "individuals from the previous ask() first"
            )
        assert self._rng is not None  # made by setup(), as _require_setup() checked
        if self._population is None:
            genomes = self._first_genomes(task, self.init_size, self._rng)
            batch = Individuals.offspring(genomes, operators="init")
        else:
            batch = self._offspring(task)
        self._pending = batch
        return batch

    def _offspring(self, task: Task) -> Individuals:
        """``batch_size`` offspring of the population, by tournament, crossover, mutation."""
        population = self._population
        # ask() calls this once the population is told (so with ids), after setup()
        assert population is not None and population.ids is not None
        assert self._rng is not None and self._random is not None
        n = self.batch_size
        crossed = self._rng.random(n) < self.p_crossover
        members = _members(_selection_fitness(population))
        with swapped_global_random(self._random):
            first = tools.selTournament(members, n, self.tournament_size)
            second = tools.selTournament(members, int(crossed.sum()), self.tournament_size)
        first_rows = np.array([m.row for m in first], dtype=np.intp)
        second_rows = np.array([m.row for m in second], dtype=np.intp)

        representation = task.representation
        genomes = population.genomes[first_rows]
        if crossed.any():
            genomes[crossed] = representation.crossover(
                genomes[crossed], population.genomes[second_rows], self._rng
            )
        genomes = representation.mutate(genomes, self._rng)

        parents = np.full((n, 2), NO_PARENT, dtype=np.int64)
        parents[:, 0] = population.ids[first_rows]
        parents[crossed, 1] = population.ids[second_rows]
        operators = np.where(crossed, "crossover", "mutation").astype(object)
        return Individuals.offspring(genomes, parents, operators)

    def tell(self, batch: Individuals) -> None:
        """Takes the evaluated batch of the last :meth:`ask` and replaces the population.

        Parameters
        ----------
        batch : Individuals
            The rows of the last :meth:`ask`, in order, with ``ids``, ``births``,
            ``fitness``, ``descriptors`` and ``status`` filled in.

        Raises
        ------
        RuntimeError
            If there is no batch waiting to be told.
        ValueError
            If ``batch`` is not the evaluated batch of the last :meth:`ask`.
        """
        self._require_setup()
        pending = self._pending
        if pending is None:
            raise CallOrderError("tell() called without a pending batch: call ask() first")
        if len(batch) != len(pending):
            raise ValueError(
                f"tell() expects the {len(pending)} individuals of the last ask(), "
                f"got {len(batch)}"
            )
        missing = [
            name
            for name in ("ids", "births", "fitness", "descriptors", "status")
            if getattr(batch, name) is None
        ]
        if missing:
            raise ValueError(f"tell() needs an evaluated batch; missing {missing}")
        if not np.array_equal(batch.parents, pending.parents):
            raise ValueError("tell() got a batch whose parents differ from the last ask()")
        self._pending = None
        self._remember(batch)
        if self._population is None:
            self._set_population(batch)
        else:
            self._set_population(self._replace(self._population, batch))

    def _replace(self, population: Individuals, offspring: Individuals) -> Individuals:
        """The next population: ok elites, then the best offspring (class docstring)."""
        mu = self.init_size
        pop_members = _members(_selection_fitness(population))
        off_members = _members(_selection_fitness(offspring))
        ok = population.ok
        assert self._random is not None  # made by setup(), before any tell()
        with swapped_global_random(self._random):  # selBest draws nothing; kept uniform
            pop_ranked = [m.row for m in tools.selBest(pop_members, len(pop_members))]
            elites = [row for row in pop_ranked if ok[row]][: self.elitism]
            n_offspring = min(mu - len(elites), len(offspring))
            best = [m.row for m in tools.selBest(off_members, n_offspring)]
        chosen = set(elites)
        rest = [row for row in pop_ranked if row not in chosen][: mu - len(elites) - n_offspring]
        parts = [
            population.take(np.array(elites, dtype=np.intp)),
            offspring.take(np.array(best, dtype=np.intp)),
            population.take(np.array(rest, dtype=np.intp)),
        ]
        return Individuals.concat(parts)

    def state_dict(self) -> dict[str, Any]:
        """The population, both generators' states and any seeded genomes, as data.

        Raises
        ------
        RuntimeError
            Before :meth:`setup`, or with a batch asked but not told.
        """
        self._require_between_batches()
        assert self._rng is not None and self._random is not None  # made by setup()
        return {**self._population_state(), "rng": generator_state(self._rng),
                "random": self._random.getstate()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores :meth:`state_dict` into this GA, just set up with the same task.

        Raises
        ------
        qdmod.state_encoding.StateError
            A missing or malformed entry.
        """
        self._require_setup()
        if not isinstance(state, dict) or "rng" not in state or "random" not in state:
            raise StateError("the GA's state must hold 'rng' and 'random'")
        self._load_population_state(state)
        self._rng = generator_from_state(state["rng"])
        assert self._random is not None  # made by setup()
        try:
            self._random.setstate(state["random"])
        except (TypeError, ValueError) as exc:
            raise StateError(f"the GA's 'random' state is malformed: {exc}") from None

    def population(self) -> Individuals:
        """The current population: the evaluated rows as told, elites first.

        Raises
        ------
        RuntimeError
            Before the first :meth:`tell`.
        """
        self._require_setup()
        if self._population is None:
            raise CallOrderError("there is no population before the first tell()")
        return self._population
