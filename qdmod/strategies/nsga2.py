"""NSGA-II with one diversity objective per descriptor (MOFD), on pymoo's NSGA-II.

Every individual is ranked on ``1 + d`` objectives, all maximised: its fitness and, for
each descriptor ``j``, its diversity (see :func:`diversity`). Diversity depends on the
population it is measured against, so it is recomputed at every survival over the
merged parents and offspring, never carried over from an earlier generation (unless the
``stale_diversity`` ablation asks for the original framework's defect, see :class:`NSGA2`).

pymoo runs in ask/tell form on opaque genomes: the problem has a single variable of
``dtype=object`` that holds, per pymoo individual, a small record with the genome, the
qdmod id it was given and the ids of its parents. Variation goes only through the task's
:class:`~qdmod.representation.Representation`.

A checkpoint stores pymoo's state as data (:meth:`NSGA2.state_dict`): its counters, its
generator and its individuals as columns, which :meth:`NSGA2.load_state_dict` builds
into new pymoo individuals; nothing is pickled.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2 as PymooNSGA2
from pymoo.algorithms.moo.nsga2 import binary_tournament
from pymoo.core.crossover import Crossover
from pymoo.core.duplicate import ElementwiseDuplicateElimination
from pymoo.core.individual import Individual
from pymoo.core.mutation import Mutation
from pymoo.core.population import Population
from pymoo.core.problem import Problem
from pymoo.core.sampling import Sampling
from pymoo.core.termination import NoTermination
from pymoo.operators.selection.tournament import TournamentSelection
from pymoo.operators.survival.rank_and_crowding import RankAndCrowding

from qdmod.errors import CallOrderError, StrategyError
from qdmod.individuals import NO_PARENT, Individuals, object_array
from qdmod.representation import Representation
from qdmod.state_encoding import (
    StateError,
    generator_from_state,
    generator_state,
    genomes_from_state,
    genomes_state,
)
from qdmod.strategies.base import initial_genomes
from qdmod.strategies.population_strategy import PopulationStrategy
from qdmod.strategies.registry import register_strategy
from qdmod.task import Task

#: How many times a short initial batch is topped up with new, distinct genomes before
#: the rest is filled with genomes that may repeat (only with ``eliminate_duplicates``).
MAX_REFILLS = 20


def diversity(descriptors: np.ndarray) -> np.ndarray:
    """The MOFD diversity of each individual, per descriptor, within a population.

    ``diversity[i, j] = mean over k of (1 - exp(-|descriptors[i, j] - descriptors[k, j]|))``,
    the mean running over the whole population, ``i`` included (its own term is 0).
    Values lie in ``[0, 1)`` and grow with the distance to the other individuals.

    Parameters
    ----------
    descriptors : numpy.ndarray
        ``(n, d)`` finite descriptors of the population.

    Returns
    -------
    numpy.ndarray
        ``(n, d)`` float64.
    """
    descriptors = np.asarray(descriptors, dtype=np.float64)
    if descriptors.ndim != 2:
        raise ValueError(f"descriptors must have shape (n, d), got {descriptors.shape}")
    out = np.zeros(descriptors.shape)
    if len(descriptors) == 0:
        return out
    for j in range(descriptors.shape[1]):
        column = descriptors[:, j]
        distance = np.abs(column[:, None] - column[None, :])
        out[:, j] = np.mean(-np.expm1(-distance), axis=1)
    return out


@dataclass(eq=False, slots=True)
class _Member:
    """What qdmod knows about one pymoo individual; stored as its only variable."""

    genome: Any
    parents: tuple[int, int]
    operator: str
    id: int | None = None
    fitness: float = np.nan
    descriptors: np.ndarray | None = None
    ok: bool = False
    #: Its diversity as first computed, kept only under the ``stale_diversity`` ablation.
    diversity: np.ndarray | None = None


def _member(individual: Individual) -> _Member:
    return cast(_Member, individual.X[0])


def _told_id(member: _Member) -> int:
    # pymoo mates and keeps only members that tell() has given their ids
    assert member.id is not None
    return member.id


def _variables(members: list[_Member]) -> np.ndarray:
    """The ``(n, 1)`` object array pymoo stores as X."""
    return object_array(members).reshape(-1, 1)


def _same_genome(a: Any, b: Any) -> bool:
    """Genome equality by the genome's own ``==`` (element-wise for arrays)."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    return bool(a == b)


class _Variation:
    """The task's representation, the strategy's generator and genome batching."""

    def __init__(self, representation: Representation, rng: np.random.Generator) -> None:
        self.representation = representation
        self.rng = rng
        self.object_genomes = np.dtype(representation.solution_dtype) == np.dtype(object)

    def stack(self, genomes: list[Any]) -> np.ndarray:
        """Genomes as the ``(n, ...)`` batch the representation expects."""
        if self.object_genomes:
            return object_array(genomes)
        return np.stack(genomes)

    def empty(self) -> np.ndarray:
        """A batch of zero genomes."""
        dim = self.representation.solution_dim
        shape = (0, *((dim,) if isinstance(dim, int) else dim))
        return np.empty(shape, dtype=self.representation.solution_dtype)


class _Sampling(Sampling):
    """Initial genomes: the seeded ones on the first draw, else ``representation.random``."""

    def __init__(self, variation: _Variation, seeds: np.ndarray | None = None) -> None:
        super().__init__()
        self.variation = variation
        #: Genomes of the first draw (a seeded run); later draws are random.
        self.seeds = seeds

    def _do(self, problem: Problem, n_samples: int, *args: Any, **kwargs: Any) -> np.ndarray:
        seeds, self.seeds = self.seeds, None
        genomes = initial_genomes(seeds, self.variation.representation, n_samples,
                                  self.variation.rng)
        return _variables(
            [_Member(g, (NO_PARENT, NO_PARENT), "init") for g in genomes]
        )


class _Crossover(Crossover):
    """One child per pair of tournament winners.

    With probability ``prob`` the child is ``representation.crossover`` of both parents;
    otherwise it is a copy of the first one. The mutation that follows turns copies into
    mutants, so the operator names are settled here.
    """

    def __init__(self, variation: _Variation, prob: float) -> None:
        super().__init__(n_parents=2, n_offsprings=1)
        self.variation = variation
        self.p_crossover = prob

    def do(
        self,
        problem: Problem,
        pop: Population,
        parents: np.ndarray | None = None,
        *args: Any,
        random_state: np.random.Generator | None = None,
        **kwargs: Any,
    ) -> Population:
        matings = pop if parents is None else pop[parents]
        first = [_member(ind) for ind in matings[:, 0]]
        second = [_member(ind) for ind in matings[:, 1]]
        children = [_Member(a.genome, (_told_id(a), NO_PARENT), "mutation") for a in first]
        crossed = np.flatnonzero(self.variation.rng.random(len(first)) < self.p_crossover)
        if len(crossed):
            genomes = self.variation.representation.crossover(
                self.variation.stack([first[k].genome for k in crossed]),
                self.variation.stack([second[k].genome for k in crossed]),
                self.variation.rng,
            )
            for k, genome in zip(crossed, genomes, strict=True):
                children[k] = _Member(genome, (_told_id(first[k]), _told_id(second[k])),
                                      "crossover")
        return Population.new("X", _variables(children))


class _Mutation(Mutation):
    """Every offspring goes through ``representation.mutate`` (probability 1)."""

    def __init__(self, variation: _Variation) -> None:
        super().__init__(prob=1.0)
        self.variation = variation

    def do(
        self, problem: Problem, pop: Population, *args: Any, **kwargs: Any
    ) -> Population:
        members = [_member(ind) for ind in pop]
        genomes = self.variation.representation.mutate(
            self.variation.stack([m.genome for m in members]), self.variation.rng
        )
        for member, genome in zip(members, genomes, strict=True):
            member.genome = genome
        return pop


class _DuplicateElimination(ElementwiseDuplicateElimination):
    """Duplicates by genome equality (pymoo's default compares float vectors)."""

    def is_equal(self, a: Individual, b: Individual) -> bool:
        return _same_genome(_member(a).genome, _member(b).genome)


class _DiversitySurvival(RankAndCrowding):
    """Rank and crowding on (fitness, diversity per descriptor), recomputed on the spot.

    F is rebuilt from the members of the merged population: minus the fitness and minus
    the diversity over the individuals that evaluated successfully. Failed individuals
    get ``F = +inf``, take no part in the diversity and ranking, and survive only when
    there are not enough others, ranked after them all (crowding 0).

    With ``stale=True`` (the original framework's defect) each member's diversity is
    computed once, over the merged set of the first survival it takes part in, and kept
    from then on: only the newcomers' values are computed, and appended to the stale
    values of the survivors.
    """

    def __init__(self, stale: bool = False) -> None:
        super().__init__()
        self.stale = stale

    def _do(
        self,
        problem: Problem,
        pop: Population,
        *args: Any,
        random_state: np.random.Generator | None = None,
        n_survive: int | None = None,
        **kwargs: Any,
    ) -> Population:
        members = [_member(ind) for ind in pop]
        ok = np.array([m.ok for m in members], dtype=bool)
        objectives = np.full((len(pop), problem.n_obj), np.inf)
        evaluated = [m for m in members if m.ok]
        if evaluated:
            fitness = np.array([m.fitness for m in evaluated])
            # an ok member has the descriptors that tell() gave it
            descriptors = np.stack([cast(np.ndarray, m.descriptors) for m in evaluated])
            current = diversity(descriptors)
            if self.stale:
                kept = []
                for member, values in zip(evaluated, current, strict=True):
                    if member.diversity is None:
                        member.diversity = values
                    kept.append(member.diversity)
                current = np.stack(kept)
            objectives[ok] = -np.column_stack([fitness, current])
        pop.set("F", objectives)

        n_survive = len(pop) if n_survive is None else n_survive
        good, failed = np.flatnonzero(ok), np.flatnonzero(~ok)
        survivors = Population.empty()
        if len(good):
            survivors = super()._do(
                problem,
                pop[good],
                random_state=random_state,
                n_survive=min(n_survive, len(good)),
            )
        n_fill = n_survive - len(survivors)
        if n_fill > 0:
            filler = pop[failed[:n_fill]]
            worst = 1 + max((ind.get("rank") for ind in survivors), default=-1)
            filler.set("rank", worst, "crowding", 0.0)
            survivors = Population.merge(survivors, filler)
        return survivors


class _Algorithm(PymooNSGA2):
    """pymoo's NSGA-II whose every infill has exactly the requested size.

    Duplicate elimination can leave pymoo's batches short. The initial batch is topped
    up with further distinct genomes (at most :data:`MAX_REFILLS` rounds); offspring
    already had pymoo's own retries. Whatever is still missing is then made without
    duplicate elimination, with a warning. So pymoo never ends the run itself, as it
    would on an empty mating.
    """

    def _initialize_infill(self) -> Population:
        sampling = self.initialization.sampling
        return self._fill(
            super()._initialize_infill(),
            self.pop_size,
            lambda n: self.initialization.do(self.problem, n, random_state=self.random_state),
            lambda n: sampling.do(self.problem, n, random_state=self.random_state),
            attempts=MAX_REFILLS,
        )

    def _infill(self) -> Population:
        def mate(n: int) -> Population:
            return self.mating.do(
                self.problem, self.pop, n, algorithm=self, random_state=self.random_state
            )

        def mate_freely(n: int) -> Population:
            return self.mating._do(
                self.problem, self.pop, n, algorithm=self, random_state=self.random_state
            )

        # pymoo's mating already retried its own n_max_iterations times
        return self._fill(
            mate(self.n_offsprings), self.n_offsprings, mate, mate_freely, attempts=0
        )

    def _fill(
        self,
        batch: Population,
        size: int,
        make: Callable[[int], Population],
        make_freely: Callable[[int], Population],
        attempts: int,
    ) -> Population:
        """Tops ``batch`` up to ``size`` rows: ``attempts`` rounds of distinct ones first."""
        for _ in range(attempts):
            if len(batch) >= size:
                break
            more = make(size - len(batch))
            batch = Population.merge(
                batch, self.eliminate_duplicates.do(more, batch, to_itself=False)
            )
        if len(batch) < size:
            warnings.warn(
                f"could only make {len(batch)} distinct genomes of {size}; the rest of "
                "the batch may repeat genomes",
                RuntimeWarning,
                stacklevel=6,  # the caller of NSGA2.ask()
            )
            batch = Population.merge(batch, make_freely(size - len(batch)))
        return batch[:size]


# -- the state as data (checkpoints) ------------------------------------------------

#: What pymoo keeps in an individual's ``data`` dict, as the dtype a state stores it in:
#: the front and crowding distance of the last survival that ranked it (read by the
#: tournament), and the generation that made it. An individual may lack some (an
#: offspring that survival did not reach has no rank).
_DATA_COLUMNS: dict[str, type[np.generic]] = {
    "rank": np.int64, "crowding": np.float64, "n_gen": np.int64, "n_iter": np.int64,
}


def _entry(state: Any, key: str, where: str) -> Any:
    """``state[key]``; a :class:`StateError` naming ``where.key`` if it is not there."""
    path = f"{where}.{key}" if where else key
    if not isinstance(state, dict):
        raise StateError(f"the NSGA-II state's {where or 'root'!r} must be a dict, got "
                         f"{type(state).__name__}")
    if key not in state:
        raise StateError(f"the NSGA-II state has no {path!r}")
    return state[key]


def _column(state: Any, key: str, where: str, kinds: str, shape: tuple[int, ...]
            ) -> np.ndarray:
    """The array ``state[key]``, checked to have a dtype kind in ``kinds`` and ``shape``."""
    value = _entry(state, key, where)
    if not isinstance(value, np.ndarray) or value.dtype.kind not in kinds \
            or value.shape != shape:
        got = (f"dtype {value.dtype}, shape {value.shape}" if isinstance(value, np.ndarray)
               else type(value).__name__)
        raise StateError(f"the NSGA-II state's '{where}.{key}' must be an array of shape "
                         f"{shape} (dtype kind {kinds!r}), got {got}")
    return value


def _value(state: Any, key: str, where: str, types: tuple[type, ...],
           optional: bool = False) -> Any:
    """The plain value ``state[key]``, checked to be one of ``types`` (or None)."""
    value = _entry(state, key, where)
    if value is None and optional:
        return None
    if not isinstance(value, types) or (bool not in types and isinstance(value, bool)):
        names = " or ".join(t.__name__ for t in types) + (" or None" if optional else "")
        raise StateError(f"the NSGA-II state's '{where}.{key}' must be {names}, got "
                         f"{value!r}")
    return value


def _members_state(table: list[Individual], n_obj: int, d: int) -> dict[str, Any]:
    """Individuals of pymoo as columns: all their :class:`_Member` fields but the genome.

    Beside them, each one's objectives ``F`` and pymoo's ``data`` (:data:`_DATA_COLUMNS`).
    """
    members = [_member(ind) for ind in table]
    n = len(members)
    diversity = np.full((n, d), np.nan)
    has_diversity = np.zeros(n, dtype=bool)
    objectives = np.empty((n, n_obj))
    data = {key: {"values": np.zeros(n, dtype=dtype), "present": np.zeros(n, dtype=bool)}
            for key, dtype in _DATA_COLUMNS.items()}
    for row, (ind, member) in enumerate(zip(table, members, strict=True)):
        if member.diversity is not None:
            diversity[row], has_diversity[row] = member.diversity, True
        f = np.asarray(ind.F, dtype=np.float64)
        if f.shape != (n_obj,):
            raise StateError(f"pymoo individual {row} has objectives of shape {f.shape}, "
                             f"not ({n_obj},): the NSGA-II state takes it between batches")
        objectives[row] = f
        # What is not stored must be what a new Individual has: qdmod never evaluates
        # through pymoo, so constraints and the evaluated set stay empty.
        if len(ind.evaluated) or np.size(ind.G) or np.size(ind.H):
            raise StateError(f"pymoo individual {row} has constraints or evaluated values, "
                             "which the NSGA-II state does not store")
        for key, value in ind.data.items():
            if key not in data:
                raise StateError(f"pymoo individual {row} holds {key!r}, which the NSGA-II "
                                 f"state does not store (it stores {sorted(data)})")
            data[key]["values"][row], data[key]["present"][row] = value, True
    return {
        "parents": np.array([m.parents for m in members], dtype=np.int64).reshape(n, 2),
        "operators": object_array([m.operator for m in members]),
        "ids": np.array([_told_id(m) for m in members], dtype=np.int64),
        "fitness": np.array([m.fitness for m in members], dtype=np.float64),
        "descriptors": np.array([cast(np.ndarray, m.descriptors) for m in members],
                                dtype=np.float64).reshape(n, d),
        "ok": np.array([m.ok for m in members], dtype=bool),
        "diversity": diversity,
        "has_diversity": has_diversity,
        "F": objectives,
        "data": data,
    }


def _members_from_state(state: Any, genomes: list[Any], n_obj: int, d: int
                        ) -> Population:
    """The pymoo individuals :func:`_members_state` recorded, with ``genomes``."""
    where = "pymoo.individuals"
    n = len(genomes)
    parents = _column(state, "parents", where, "i", (n, 2))
    operators = _column(state, "operators", where, "O", (n,))
    if not all(isinstance(op, str) for op in operators):
        raise StateError(f"the NSGA-II state's '{where}.operators' must hold strings")
    ids = _column(state, "ids", where, "i", (n,))
    fitness = _column(state, "fitness", where, "f", (n,))
    descriptors = _column(state, "descriptors", where, "f", (n, d))
    ok = _column(state, "ok", where, "b", (n,))
    diversity = _column(state, "diversity", where, "f", (n, d))
    has_diversity = _column(state, "has_diversity", where, "b", (n,))
    objectives = _column(state, "F", where, "f", (n, n_obj))
    data = _entry(state, "data", where)
    columns = {}
    for key, dtype in _DATA_COLUMNS.items():
        column = _entry(data, key, f"{where}.data")
        kind = np.dtype(dtype).kind
        columns[key] = (_column(column, "values", f"{where}.data.{key}", kind, (n,)),
                        _column(column, "present", f"{where}.data.{key}", "b", (n,)))
    unknown = sorted(set(data) - set(_DATA_COLUMNS))
    if unknown:
        raise StateError(f"the NSGA-II state's '{where}.data' has unknown entries {unknown}")

    members = [
        _Member(
            genome,
            (int(parents[row, 0]), int(parents[row, 1])),
            str(operators[row]),
            int(ids[row]),
            float(fitness[row]),
            np.array(descriptors[row], dtype=np.float64),
            bool(ok[row]),
            np.array(diversity[row], dtype=np.float64) if has_diversity[row] else None,
        )
        for row, genome in enumerate(genomes)
    ]
    individuals = Population.new("X", _variables(members)) if n else Population.empty()
    for row, ind in enumerate(individuals):
        ind.F = np.array(objectives[row], dtype=np.float64)
        for key, (values, present) in columns.items():
            if present[row]:
                value = values[row]
                ind.data[key] = int(value) if value.dtype.kind == "i" else value
    return individuals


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
        self._variation = _Variation(task.representation, rng)
        self._algorithm = _Algorithm(
            pop_size=int(self.init_size),
            n_offsprings=int(self.batch_size),
            sampling=_Sampling(self._variation, self._initial_genomes),
            selection=TournamentSelection(func_comp=binary_tournament),
            crossover=_Crossover(self._variation, float(self.p_crossover)),
            mutation=_Mutation(self._variation),
            survival=_DiversitySurvival(stale=bool(self.stale_diversity)),
            eliminate_duplicates=(
                _DuplicateElimination() if self.eliminate_duplicates else False
            ),
            seed=pymoo_seed,
        )
        self._algorithm.tournament_type = "comp_by_rank_and_crowding"
        problem = Problem(n_var=1, n_obj=1 + task.descriptor_space.dim, vtype=object)
        self._algorithm.setup(problem, termination=NoTermination())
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
        members = [_member(ind) for ind in off]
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
            member = _member(ind)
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
        survivors = [row_of[_told_id(_member(ind))] for ind in self._algorithm.pop]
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
        self._require_between_batches()
        representation = self._variation.representation
        seeds = self._algorithm.initialization.sampling.seeds
        return {
            **self._population_state(),
            "rng": generator_state(self._variation.rng),
            "sampling_seeds": None if seeds is None
            else genomes_state(seeds, representation),
            "pymoo": self._pymoo_state(),
        }

    def _pymoo_state(self) -> dict[str, Any]:
        """The part of :meth:`state_dict` that is pymoo's NSGA-II."""
        algorithm = self._algorithm
        task = self._require_setup()
        pop = algorithm.pop
        # Every individual pymoo refers to, once: the population first (in its order,
        # which is the order of self._population), then the rest of the last batch.
        table: list[Individual] = [] if pop is None else list(pop)
        row_of = {id(ind): row for row, ind in enumerate(table)}

        def rows(individuals: Population | None) -> np.ndarray | None:
            if individuals is None:
                return None
            out = []
            for ind in individuals:
                if id(ind) not in row_of:
                    row_of[id(ind)] = len(table)
                    table.append(ind)
                out.append(row_of[id(ind)])
            return np.array(out, dtype=np.int64)

        off, opt = rows(algorithm.off), rows(algorithm.opt)
        n_pop = None if pop is None else len(pop)
        members = _members_state(table, algorithm.problem.n_obj, task.descriptor_space.dim)
        if not np.array_equal(members["ids"][: n_pop or 0], self._population_ids()):
            raise StrategyError("pymoo's population is not the strategy's population")
        extra = [_member(ind).genome for ind in table[n_pop or 0:]]
        genomes = self._variation.stack(extra) if extra else self._variation.empty()
        termination = algorithm.termination
        return {
            "random_state": generator_state(algorithm.random_state),
            "is_initialized": bool(algorithm.is_initialized),
            "n_iter": None if algorithm.n_iter is None else int(algorithm.n_iter),
            "n_eval": int(algorithm.evaluator.n_eval),
            "start_time": algorithm.start_time,
            "force_termination": bool(termination.force_termination),
            "termination_perc": float(termination.perc),
            "callback_initialized": bool(algorithm.callback.is_initialized),
            "display_initialized": bool(algorithm.display.is_initialized),
            "n_pop": n_pop,
            "off": off,
            "opt": opt,
            "individuals": members,
            "other_genomes": genomes_state(genomes, self._variation.representation),
        }

    def _population_ids(self) -> np.ndarray:
        """The ids of the population's rows, in order (none before the first tell)."""
        population = self._population
        if population is None or population.ids is None:
            return np.empty(0, dtype=np.int64)
        return population.ids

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
            rng = generator_from_state(_entry(state, "rng", ""))
            seeds = _entry(state, "sampling_seeds", "")
            sampling_seeds = None if seeds is None else genomes_from_state(
                seeds, task.representation
            )
            parsed = self._pymoo_from_state(_entry(state, "pymoo", ""))
        except StateError:
            self._set_population(before[0])
            self._initial_genomes = before[1]
            raise
        self._variation.rng = rng
        self._algorithm.initialization.sampling.seeds = sampling_seeds
        algorithm = self._algorithm
        for name, value in parsed.pop("termination").items():
            setattr(algorithm.termination, name, value)
        algorithm.callback.is_initialized = parsed.pop("callback_initialized")
        algorithm.display.is_initialized = parsed.pop("display_initialized")
        algorithm.evaluator.n_eval = parsed.pop("n_eval")
        for name, value in parsed.items():  # random_state, counters, pop, off, opt
            setattr(algorithm, name, value)
        self._pending = None

    def _pymoo_from_state(self, state: Any) -> dict[str, Any]:
        """The pymoo part of :meth:`load_state_dict`, checked and built but not yet set."""
        task = self._require_setup()
        where = "pymoo"
        n_pop = _value(state, "n_pop", where, (int,), optional=True)
        is_initialized = _value(state, "is_initialized", where, (bool,))
        population = self._population
        if (n_pop is None) != (population is None) or is_initialized != (n_pop is not None):
            raise StateError("the NSGA-II state's pymoo population, its 'is_initialized' and "
                             "its qdmod population disagree")
        if population is not None and len(population) != n_pop:
            raise StateError(f"the NSGA-II state's pymoo population has {n_pop} individuals, "
                             f"its qdmod population {len(population)}")
        if n_pop is not None and n_pop != self.init_size:
            raise StateError(f"the NSGA-II state has a population of {n_pop}, but this "
                             f"strategy's init_size is {self.init_size}")
        n_pop = n_pop or 0
        others = genomes_from_state(_entry(state, "other_genomes", where), task.representation)
        genomes: list[Any] = []
        if population is not None:
            genomes = [np.array(g) if isinstance(g, np.ndarray) else g
                       for g in population.genomes]
        genomes.extend(others)
        individuals = _members_from_state(
            _entry(state, "individuals", where), genomes, self._algorithm.problem.n_obj,
            task.descriptor_space.dim,
        )
        ids = np.array([_told_id(_member(ind)) for ind in individuals[:n_pop]],
                       dtype=np.int64)
        if not np.array_equal(ids, self._population_ids()):
            raise StateError("the NSGA-II state's pymoo population is not its qdmod "
                             "population (their ids differ)")

        def subset(key: str) -> Population | None:
            index = _entry(state, key, where)
            if index is None:
                return None
            if not isinstance(index, np.ndarray) or index.dtype.kind != "i" \
                    or index.ndim != 1 or not np.all((index >= 0) & (index < len(genomes))):
                raise StateError(f"the NSGA-II state's '{where}.{key}' must be an int array "
                                 f"of rows of its {len(genomes)} individuals, or None")
            return individuals[index]

        start_time = _value(state, "start_time", where, (float, int), optional=True)
        return {
            "random_state": generator_from_state(_entry(state, "random_state", where)),
            "is_initialized": is_initialized,
            "n_iter": _value(state, "n_iter", where, (int,), optional=True),
            "n_eval": _value(state, "n_eval", where, (int,)),
            "start_time": start_time,
            "termination": {
                "force_termination": _value(state, "force_termination", where, (bool,)),
                "perc": float(_value(state, "termination_perc", where, (float, int))),
            },
            "callback_initialized": _value(state, "callback_initialized", where, (bool,)),
            "display_initialized": _value(state, "display_initialized", where, (bool,)),
            "pop": None if population is None else individuals[np.arange(n_pop)],
            "off": subset("off"),
            "opt": subset("opt"),
        }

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
