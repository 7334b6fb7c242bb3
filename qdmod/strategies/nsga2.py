"""NSGA-II with one diversity objective per descriptor (MOFD), on pymoo's NSGA-II.

Every individual is ranked on ``1 + d`` objectives, all maximised: its fitness and, for
each descriptor ``j``, its diversity (see :func:`diversity`). Diversity depends on the
population it is measured against, so it is recomputed at every survival over the
merged parents and offspring, never carried over from an earlier generation (unless the
``stale_diversity`` ablation asks for the original framework's defect, see :class:`NSGA2`).

pymoo runs in ask/tell form on opaque genomes: the problem has a single variable of
``dtype=object`` that holds, per pymoo individual, a small record with the genome, the
qdmod id it was given and the ids of its parents
(:mod:`qdmod.strategies.nsga2_members`). Variation goes only through the task's
:class:`~qdmod.representation.Representation`. This module holds the strategy; pymoo's
operators, survival and algorithm are in :mod:`qdmod.strategies.nsga2_pymoo`.

A checkpoint stores pymoo's state as data (:meth:`NSGA2.state_dict`): its counters, its
generator and its individuals as columns, which :meth:`NSGA2.load_state_dict` builds
into new pymoo individuals; nothing is pickled (:mod:`qdmod.strategies.nsga2_state`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pymoo.core.population import Population

from qdmod.errors import CallOrderError, StateError, StrategyError
from qdmod.individuals import Individuals, object_array
from qdmod.strategies.nsga2_members import Variation, member_of, told_id
from qdmod.strategies.nsga2_pymoo import MAX_REFILLS, diversity, make_algorithm
from qdmod.strategies.nsga2_state import load_state_entries, state_entries
from qdmod.strategies.population_strategy import PopulationStrategy
from qdmod.strategies.registry import register_strategy
from qdmod.task import Task

__all__ = ["MAX_REFILLS", "NSGA2", "diversity"]


@register_strategy("nsga2", aliases=("mofd",))
class NSGA2(PopulationStrategy):
    """NSGA-II on fitness plus one diversity objective per descriptor (the paper's MOFD).

    The population has ``init_size`` individuals. Each later batch holds ``batch_size``
    offspring, each made from binary-tournament winners (rank first, then crowding
    distance): with probability ``p_crossover`` by ``representation.crossover`` of two
    winners, then ``representation.mutate``; otherwise by ``representation.mutate`` of
    one winner. Survival keeps the best ``init_size`` of parents and offspring by
    non-dominated rank and crowding distance on the objectives (fitness,
    ``diversity_0``, ..., ``diversity_{d-1}``), all maximised, with diversity (see
    :func:`diversity`) recomputed over the merged set of successfully evaluated
    individuals. Failed individuals rank after every other one.

    Parameters
    ----------
    batch_size : int
        Offspring per batch after the first.
    init_size : int
        Size of the random initial batch and of the population.
    p_crossover : float
        Probability, in ``[0, 1]``, that an offspring is a crossover child.
    eliminate_duplicates : bool
        Whether offspring equal (by ``==`` on genomes, element-wise for arrays) to a
        member of the population or of the same batch are replaced by new ones. Batches
        keep their size: if the genome space runs out of distinct genomes, a
        ``RuntimeWarning`` is issued and the batch is completed with repeats.
    stale_diversity : bool
        An ablation, off by default: reproduce the original framework's defect of
        keeping each individual's diversity as it was first computed (over the merged
        population of the generation it was born in) instead of recomputing it at every
        survival. Survivors then keep diversity values measured against populations that
        no longer exist, and the newcomers' values are appended to them.

    Notes
    -----
    The parent ids of the offspring are ``(parent, -1)`` for mutation, ``(a, b)`` for
    crossover and ``(-1, -1)`` for the initial batch, with operators ``"mutation"``,
    ``"crossover"`` and ``"init"``.
    """

    def __init__(
        self,
        *,
        batch_size: int = 200,
        init_size: int = 200,
        p_crossover: float = 0.2,
        eliminate_duplicates: bool = False,
        stale_diversity: bool = False,
    ) -> None:
        super().__init__(batch_size=batch_size, init_size=init_size)
        self.p_crossover = p_crossover
        self.eliminate_duplicates = eliminate_duplicates
        self.stale_diversity = stale_diversity

    def _validate(self) -> None:
        super()._validate()
        p = self.p_crossover
        if isinstance(p, bool) or not isinstance(p, int | float | np.number) or not 0 <= p <= 1:
            raise ValueError(f"p_crossover must be a probability in [0, 1], got {p!r}")
        for name in ("eliminate_duplicates", "stale_diversity"):
            value = getattr(self, name)
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"{name} must be a bool, got {value!r}")

    def setup(self, task: Task, seed: np.random.SeedSequence) -> None:
        """Binds the strategy to ``task`` and builds a fresh pymoo NSGA-II.

        Parameters
        ----------
        task : Task
            The task whose representation varies genomes and whose descriptor space
            sets the number of diversity objectives and the archive.
        seed : numpy.random.SeedSequence
            The source of all randomness. It is read, not consumed: the same sequence
            gives the same run every time.
        """
        self._validate()
        rng = np.random.default_rng(seed)
        pymoo_seed = int(rng.integers(2**63))
        self._variation = Variation(task.representation, rng)
        self._algorithm = make_algorithm(
            self._variation,
            init_size=int(self.init_size),
            batch_size=int(self.batch_size),
            p_crossover=float(self.p_crossover),
            eliminate_duplicates=bool(self.eliminate_duplicates),
            stale_diversity=bool(self.stale_diversity),
            seeds=self._initial_genomes,
            seed=pymoo_seed,
            n_descriptors=task.descriptor_space.dim,
        )
        self._pending: Population | None = None
        self._bind(task)

    def ask(self) -> Individuals:
        """The next batch: ``init_size`` random genomes first, then ``batch_size`` offspring.

        Returns
        -------
        Individuals
            Genomes, ``(n, 2)`` parent ids and operators; no ids, births or evaluation.

        Raises
        ------
        RuntimeError
            If the previous batch has not been told yet.
        """
        self._require_setup()
        if self._pending is not None:
            raise CallOrderError(
                "ask() was called again before the previous batch was passed to tell()"
            )
        if not self._algorithm.has_next():
            raise StrategyError("pymoo's termination fired; it must never end a qdmod run")
        off = self._algorithm.ask()
        expected = self.init_size if self._population is None else self.batch_size
        if off is None or len(off) != expected:
            n = 0 if off is None else len(off)
            raise StrategyError(f"pymoo returned {n} of {expected} individuals")
        members = [member_of(ind) for ind in off]
        self._pending = off
        return Individuals.offspring(
            self._variation.stack([m.genome for m in members]),
            parents=np.array([m.parents for m in members], dtype=np.int64),
            operators=object_array([m.operator for m in members]),
        )

    def tell(self, batch: Individuals) -> None:
        """Takes the evaluated batch of the last :meth:`ask` and runs survival.

        Parameters
        ----------
        batch : Individuals
            The rows of the last :meth:`ask`, in order, with ids, births, fitness,
            descriptors and status filled in. Rows whose status is not ``"ok"`` (or
            whose values are not finite) count as failed.

        Raises
        ------
        RuntimeError
            If there is no batch awaiting evaluation.
        ValueError
            If ``batch`` does not match it or is not evaluated.
        """
        self._require_setup()
        if self._pending is None:
            raise CallOrderError("tell() was called without a batch from ask()")
        off = self._pending
        if len(batch) != len(off):
            raise ValueError(f"batch has {len(batch)} rows, the last ask() returned {len(off)}")
        missing = [
            name for name in ("ids", "births", "fitness", "descriptors", "status", "errors")
            if getattr(batch, name) is None
        ]
        if missing:
            raise ValueError(f"batch must be evaluated and have ids; missing {missing}")
        assert batch.ids is not None and batch.fitness is not None  # checked just above
        assert batch.descriptors is not None
        ok = batch.ok & np.isfinite(batch.fitness) & np.isfinite(batch.descriptors).all(axis=1)
        for ind, row in zip(off, range(len(batch)), strict=True):
            member = member_of(ind)
            member.id = int(batch.ids[row])
            member.fitness = float(batch.fitness[row])
            member.descriptors = np.array(batch.descriptors[row], dtype=np.float64)
            member.ok = bool(ok[row])

        merged = batch if self._population is None else Individuals.concat(
            [self._population, batch]
        )
        self._pending = None
        self._remember(batch)
        self._algorithm.tell(infills=off)
        assert merged.ids is not None  # the population and the batch have ids
        row_of = {int(i): row for row, i in enumerate(merged.ids)}
        survivors = [row_of[told_id(member_of(ind))] for ind in self._algorithm.pop]
        self._set_population(merged.take(np.array(survivors, dtype=np.int64)))

    def state_dict(self) -> dict[str, Any]:
        """The strategy's state between two batches, as data (no pickle).

        It holds the population and any seeded genomes (as
        :class:`~qdmod.strategies.PopulationStrategy` records them), the genomes the
        first draw will still take, both random generators (the variation's and pymoo's),
        and pymoo's NSGA-II as it stands: its counters and termination, and every
        individual it refers to (its population, the last batch it was told, its
        optimum) with what pymoo reads from them next (objectives ``F``, ``rank`` and
        ``crowding``, the generation that made them) and the qdmod record each carries
        (ids, parents, operator, evaluation, and the diversity kept by
        ``stale_diversity``). The population's genomes are stored once, with the
        population; only those of the last batch's offspring that did not survive are
        stored beside it.

        Returns
        -------
        dict
            A :mod:`qdmod.state_encoding` tree for :meth:`load_state_dict`.

        Raises
        ------
        RuntimeError
            Before :meth:`setup`, or with a batch asked but not told.
        """
        task = self._require_between_batches()
        return {
            **self._population_state(),
            **state_entries(self._variation, self._algorithm, self._population,
                            task.descriptor_space.dim),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores :meth:`state_dict` into this strategy, just set up with the same task.

        pymoo's individuals are built anew from the data (``Population.new``); nothing is
        unpickled. Afterwards the strategy asks and ranks exactly as the one that gave
        ``state`` would have.

        Parameters
        ----------
        state : dict
            What :meth:`state_dict` returned, possibly through a state file.

        Raises
        ------
        qdmod.state_encoding.StateError
            A missing or malformed entry (the message names it), or a state that does not
            fit this strategy's parameters or task. The strategy is then left as
            :meth:`setup` made it.
        """
        task = self._require_setup()
        if not isinstance(state, dict):
            raise StateError(f"the NSGA-II state must be a dict, got {type(state).__name__}")
        before = self._population, self._initial_genomes
        try:
            self._load_population_state(state)
            load_state_entries(state, self._variation, self._algorithm, self._population,
                               self.init_size, task.descriptor_space.dim)
        except StateError:
            self._set_population(before[0])
            self._initial_genomes = before[1]
            raise
        self._pending = None

    def population(self) -> Individuals:
        """The current population, in pymoo's order, as evaluated rows.

        Returns
        -------
        Individuals
            ``init_size`` rows with every column filled (empty before the first
            :meth:`tell`). It may hold failed rows only while fewer than ``init_size``
            individuals have evaluated successfully.
        """
        task = self._require_setup()
        if self._population is not None:
            return self._population
        d = task.descriptor_space.dim
        return Individuals(
            genomes=self._variation.empty(),
            parents=np.empty((0, 2), dtype=np.int64),
            operators=np.empty(0, dtype=object),
            ids=np.empty(0, dtype=np.int64),
            births=np.empty(0, dtype=np.int64),
            fitness=np.empty(0),
            descriptors=np.empty((0, d)),
            status=np.empty(0, dtype=object),
            errors=np.empty(0, dtype=object),
        )

    def population_extras(self) -> dict[str, np.ndarray]:
        """NSGA-II's view of each row of :meth:`population`.

        Returns
        -------
        dict of str to numpy.ndarray
            ``rank`` (``(n,)`` int64, 0 is the first front), ``crowding`` (``(n,)``
            float64, inf at the front's extremes), and ``diversity_<name>`` per
            descriptor (``(n,)`` float64), as computed at the last survival over the
            parents and offspring it ranked; NaN for failed rows.
        """
        task = self._require_setup()
        pop = self._algorithm.pop if self._population is not None else Population.empty()
        objectives = -np.asarray(pop.get("F"), dtype=np.float64).reshape(
            len(pop), self._algorithm.problem.n_obj
        )
        objectives[~np.isfinite(objectives)] = np.nan
        extras = {
            "rank": np.asarray(pop.get("rank"), dtype=np.int64).reshape(len(pop)),
            "crowding": np.asarray(pop.get("crowding"), dtype=np.float64).reshape(len(pop)),
        }
        for j, name in enumerate(task.descriptor_space.names):
            extras[f"diversity_{name}"] = objectives[:, 1 + j]
        return extras
