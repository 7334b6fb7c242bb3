"""The pymoo side of :class:`~qdmod.strategies.NSGA2`: pymoo's NSGA-II on genomes.

pymoo runs in ask/tell form on the :class:`~qdmod.strategies.nsga2_members.Member`
records its individuals carry; its operators vary genomes only through the task's
:class:`~qdmod.representation.Representation`. Survival ranks on ``1 + d`` objectives,
all maximised: the fitness and, for each descriptor ``j``, the :func:`diversity`,
recomputed over the merged parents and offspring at every survival.
:func:`make_algorithm` assembles pymoo's NSGA-II from these parts. Only the NSGA-II
strategy's modules import this one, so pymoo loads only when that strategy is used.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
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

from qdmod.individuals import NO_PARENT
from qdmod.strategies.base import initial_genomes
from qdmod.strategies.nsga2_members import Member, Variation, as_variables, member_of, told_id

__all__ = ["MAX_REFILLS", "Algorithm", "diversity", "make_algorithm"]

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


def _same_genome(a: Any, b: Any) -> bool:
    """Genome equality by the genome's own ``==`` (element-wise for arrays)."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    return bool(a == b)


class _Sampling(Sampling):
    """Initial genomes: the seeded ones on the first draw, else ``representation.random``."""

    def __init__(self, variation: Variation, seeds: np.ndarray | None = None) -> None:
        super().__init__()
        self.variation = variation
        #: Genomes of the first draw (a seeded run); later draws are random.
        self.seeds = seeds

    def _do(self, problem: Problem, n_samples: int, *args: Any, **kwargs: Any) -> np.ndarray:
        seeds, self.seeds = self.seeds, None
        genomes = initial_genomes(seeds, self.variation.representation, n_samples,
                                  self.variation.rng)
        return as_variables(
            [Member(g, (NO_PARENT, NO_PARENT), "init") for g in genomes]
        )


class _Crossover(Crossover):
    """One child per pair of tournament winners.

    With probability ``prob`` the child is ``representation.crossover`` of both parents;
    otherwise it is a copy of the first one. The mutation that follows turns copies into
    mutants, so the operator names are settled here.
    """

    def __init__(self, variation: Variation, prob: float) -> None:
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
        first = [member_of(ind) for ind in matings[:, 0]]
        second = [member_of(ind) for ind in matings[:, 1]]
        children = [Member(a.genome, (told_id(a), NO_PARENT), "mutation") for a in first]
        crossed = np.flatnonzero(self.variation.rng.random(len(first)) < self.p_crossover)
        if len(crossed):
            genomes = self.variation.representation.crossover(
                self.variation.stack([first[k].genome for k in crossed]),
                self.variation.stack([second[k].genome for k in crossed]),
                self.variation.rng,
            )
            for k, genome in zip(crossed, genomes, strict=True):
                children[k] = Member(genome, (told_id(first[k]), told_id(second[k])),
                                      "crossover")
        return Population.new("X", as_variables(children))


class _Mutation(Mutation):
    """Every offspring goes through ``representation.mutate`` (probability 1)."""

    def __init__(self, variation: Variation) -> None:
        super().__init__(prob=1.0)
        self.variation = variation

    def do(
        self, problem: Problem, pop: Population, *args: Any, **kwargs: Any
    ) -> Population:
        members = [member_of(ind) for ind in pop]
        genomes = self.variation.representation.mutate(
            self.variation.stack([m.genome for m in members]), self.variation.rng
        )
        for member, genome in zip(members, genomes, strict=True):
            member.genome = genome
        return pop


class _DuplicateElimination(ElementwiseDuplicateElimination):
    """Duplicates by genome equality (pymoo's default compares float vectors)."""

    def is_equal(self, a: Individual, b: Individual) -> bool:
        return _same_genome(member_of(a).genome, member_of(b).genome)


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
        members = [member_of(ind) for ind in pop]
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


class Algorithm(PymooNSGA2):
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


def make_algorithm(
    variation: Variation,
    *,
    init_size: int,
    batch_size: int,
    p_crossover: float,
    eliminate_duplicates: bool,
    stale_diversity: bool,
    seeds: np.ndarray | None,
    seed: int,
    n_descriptors: int,
) -> Algorithm:
    """A fresh pymoo NSGA-II, set up on a problem of ``1 + n_descriptors`` objectives.

    Parameters
    ----------
    variation : Variation
        The representation and generator its operators vary genomes with.
    init_size : int
        The population size (and that of the first batch).
    batch_size : int
        Offspring per later batch.
    p_crossover : float
        Probability that an offspring is a crossover child.
    eliminate_duplicates : bool
        Whether batches replace genomes equal to one of the population or of the batch.
    stale_diversity : bool
        The ablation that keeps each member's diversity as first computed.
    seeds : numpy.ndarray or None
        Genomes of the first draw (a seeded run), or None for random ones.
    seed : int
        pymoo's own seed.
    n_descriptors : int
        The number of descriptors, hence of diversity objectives.

    Returns
    -------
    Algorithm
        Set up with no termination, to be driven by ``ask`` and ``tell``.
    """
    algorithm = Algorithm(
        pop_size=init_size,
        n_offsprings=batch_size,
        sampling=_Sampling(variation, seeds),
        selection=TournamentSelection(func_comp=binary_tournament),
        crossover=_Crossover(variation, p_crossover),
        mutation=_Mutation(variation),
        survival=_DiversitySurvival(stale=stale_diversity),
        eliminate_duplicates=_DuplicateElimination() if eliminate_duplicates else False,
        seed=seed,
    )
    algorithm.tournament_type = "comp_by_rank_and_crowding"
    problem = Problem(n_var=1, n_obj=1 + n_descriptors, vtype=object)
    algorithm.setup(problem, termination=NoTermination())
    return algorithm
