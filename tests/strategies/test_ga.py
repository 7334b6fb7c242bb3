"""Tests of the generational GA (SOFO), driven by a small local ask/evaluate/tell loop."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from ribs.archives import GridArchive

from qdmod.descriptor_space import DescriptorSpace
from qdmod.individuals import Individuals
from qdmod.representation import ObjectRepresentation
from qdmod.strategies import make_strategy, strategy_class
from qdmod.strategies.ga import GA, swapped_global_random
from qdmod.task import Task
from qdmod.tasks import Arm, Sphere

# --------------------------------------------------------------------------- helpers

#: ``evaluate(genomes, ids) -> (fitness, descriptors, status)`` used by :func:`drive`.
Evaluator = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def task_evaluator(task: Task) -> Evaluator:
    """Evaluates with the task itself; every row "ok"."""

    def evaluate(genomes: np.ndarray, ids: np.ndarray) -> tuple[Any, Any, Any]:
        e = task.evaluate(genomes)
        return e.fitness, e.descriptors, np.full(len(ids), "ok", dtype=object)

    return evaluate


def drive(
    strategy: GA,
    task: Task,
    batches: int,
    seed: int | np.random.SeedSequence,
    evaluate: Evaluator | None = None,
    on_tell: Callable[[GA, Individuals, Individuals], None] | None = None,
    between: Callable[[], None] | None = None,
) -> list[Individuals]:
    """Runs ``batches`` ask/tell rounds like the Optimizer will; returns the told batches.

    ``on_tell(strategy, population_before, told_batch)`` runs after every tell but the
    first; ``between()`` runs between rounds (e.g. to disturb the global ``random``).
    """
    evaluate = evaluate or task_evaluator(task)
    if not isinstance(seed, np.random.SeedSequence):
        seed = np.random.SeedSequence(seed)
    strategy.setup(task, seed)
    next_id = evals = 0
    told = []
    for _ in range(batches):
        before = strategy.population() if told else None
        b = strategy.ask()
        n = len(b)
        ids = np.arange(next_id, next_id + n)
        fitness, descriptors, status = evaluate(b.genomes, ids)
        b = b.with_(
            ids=ids,
            births=np.full(n, evals),
            fitness=np.asarray(fitness, dtype=np.float64),
            descriptors=np.asarray(descriptors, dtype=np.float64),
            status=np.asarray(status, dtype=object),
            errors=np.where(status == "ok", None, "injected failure").astype(object),
        )
        strategy.tell(b)
        told.append(b)
        if on_tell is not None and before is not None:
            on_tell(strategy, before, b)
        if between is not None:
            between()
        next_id += n
        evals += n
    return told


class LineTask(Task):
    """One real gene; fitness and descriptor are the gene itself."""

    name = "line"

    def __init__(self) -> None:
        from qdmod.representations.gaussian_vector import GaussianVector

        self.representation = GaussianVector(1, sigma=0.1)
        self.descriptor_space = DescriptorSpace.uniform(("x",), -5.0, 5.0, 10)

    def evaluate_one(self, genome: Any) -> tuple[float, np.ndarray]:
        return float(genome[0]), np.asarray(genome, dtype=np.float64)

    def __repr__(self) -> str:
        return "LineTask()"


@dataclass(frozen=True, eq=False)
class Tagged:
    """An object genome that remembers how it was made (compared by identity)."""

    value: float
    op: str
    sources: tuple[Tagged, ...] = ()


class TaggedRepresentation(ObjectRepresentation):
    """Object genomes whose variation history can be checked exactly."""

    def random_one(self, rng: np.random.Generator) -> Tagged:
        return Tagged(float(rng.normal()), "init")

    def mutate_one(self, genome: Tagged, rng: np.random.Generator) -> Tagged:
        return Tagged(genome.value + float(rng.normal(scale=0.1)), "mutation", (genome,))

    def crossover_one(self, first: Tagged, second: Tagged, rng: np.random.Generator) -> Tagged:
        return Tagged((first.value + second.value) / 2, "crossover", (first, second))


class TaggedTask(Task):
    """Object-genome task: fitness and descriptor are ``genome.value``."""

    name = "tagged"

    def __init__(self) -> None:
        self.representation = TaggedRepresentation()
        self.descriptor_space = DescriptorSpace.uniform(("value",), -5.0, 5.0, 20)

    def evaluate_one(self, genome: Tagged) -> tuple[float, np.ndarray]:
        return genome.value, np.array([genome.value])

    def __repr__(self) -> str:
        return "TaggedTask()"


def tell_values(
    strategy: GA,
    batch: Individuals,
    first_id: int,
    fitness: list[float],
    status: list[str] | None = None,
) -> None:
    """Tells ``batch`` with hand-chosen fitness and status ("failed" rows get NaN)."""
    n = len(batch)
    status_arr = np.array(status or ["ok"] * n, dtype=object)
    fit = np.asarray(fitness, dtype=np.float64)
    fit = np.where(status_arr == "failed", np.nan, fit)
    strategy.tell(
        batch.with_(
            ids=np.arange(first_id, first_id + n),
            births=np.full(n, first_id),
            fitness=fit,
            descriptors=np.zeros((n, 1)),
            status=status_arr,
            errors=np.full(n, None, dtype=object),
        )
    )


def assert_same_run(a: list[Individuals], b: list[Individuals]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.genomes, y.genomes)
        np.testing.assert_array_equal(x.parents, y.parents)
        np.testing.assert_array_equal(x.operators, y.operators)
        np.testing.assert_array_equal(x.fitness, y.fitness)


def expected_tournament_rank(n: int, k: int) -> float:
    """Mean normalised rank (0 worst, 1 best) of the best of ``k`` draws from ``n``."""
    r = np.arange(n)
    p = ((r + 1) / n) ** k - (r / n) ** k
    return float(np.sum(r * p) / (n - 1))


# ----------------------------------------------------------------------------- tests


def test_registered_under_ga_and_sofo() -> None:
    assert strategy_class("ga") is GA
    assert strategy_class("SOFO") is GA
    strategy = make_strategy("sofo", elitism=3)
    assert isinstance(strategy, GA)
    assert strategy.elitism == 3
    assert GA().params() == {
        "batch_size": 200,
        "init_size": 200,
        "tournament_size": 2,
        "elitism": 10,
        "p_crossover": 0.2,
    }
    assert repr(GA(elitism=4)).startswith("GA(batch_size=200, init_size=200")


def test_constructor_is_keyword_only() -> None:
    with pytest.raises(TypeError):
        GA(200)  # type: ignore[misc]


@pytest.mark.parametrize(
    ("params", "name"),
    [
        ({"batch_size": 0}, "batch_size"),
        ({"batch_size": 2.5}, "batch_size"),
        ({"init_size": -1}, "init_size"),
        ({"tournament_size": 0}, "tournament_size"),
        ({"tournament_size": 1.5}, "tournament_size"),
        ({"tournament_size": True}, "tournament_size"),
        ({"elitism": -1}, "elitism"),
        ({"elitism": 201}, "elitism"),
        ({"elitism": 2.0}, "elitism"),
        ({"p_crossover": 1.5}, "p_crossover"),
        ({"p_crossover": -0.1}, "p_crossover"),
        ({"p_crossover": float("nan")}, "p_crossover"),
        ({"p_crossover": "0.2"}, "p_crossover"),
        ({"batch_size": 50, "init_size": 200, "elitism": 10}, "batch_size"),
    ],
)
def test_invalid_params_raise_naming_the_parameter(params: dict[str, Any], name: str) -> None:
    strategy = GA(**params)  # the constructor only stores
    value = params[name]
    # qdmod's rule: a non-integer (a bool, 2.0) for an integer is a TypeError.
    not_an_int = isinstance(value, bool) or not isinstance(value, int)
    integers = ("batch_size", "init_size", "tournament_size", "elitism")
    with pytest.raises(TypeError if name in integers and not_an_int else ValueError,
                       match=name):
        strategy.setup(LineTask(), np.random.SeedSequence(0))


def test_protocol_misuse_raises_clear_errors() -> None:
    strategy = GA(batch_size=6, init_size=4, elitism=1)
    with pytest.raises(RuntimeError, match="setup"):
        strategy.ask()
    strategy.setup(LineTask(), np.random.SeedSequence(0))
    assert len(strategy.archive) == 0
    with pytest.raises(RuntimeError, match="population"):
        strategy.population()
    with pytest.raises(RuntimeError, match="ask"):
        tell_values(strategy, Individuals.offspring(np.zeros((4, 1))), 0, [0.0] * 4)
    batch = strategy.ask()
    with pytest.raises(RuntimeError, match="twice"):
        strategy.ask()
    with pytest.raises(ValueError, match="4 individuals"):
        tell_values(strategy, batch.take(slice(0, 3)), 0, [0.0] * 3)
    with pytest.raises(ValueError, match="evaluated"):
        strategy.tell(batch)
    tell_values(strategy, batch, 0, [1.0, 2.0, 3.0, 4.0])  # the pending batch survives
    assert len(strategy.ask()) == 6
    with pytest.raises(TypeError, match="SeedSequence"):
        strategy.setup(LineTask(), 0)  # type: ignore[arg-type]


def test_batches_are_exactly_init_size_then_batch_size() -> None:
    sizes, pop_sizes = [], []
    told = drive(
        GA(batch_size=30, init_size=20, elitism=5, p_crossover=0.5),
        Sphere(dim=4),
        6,
        seed=1,
        on_tell=lambda s, _before, _b: pop_sizes.append(len(s.population())),
    )
    sizes = [len(b) for b in told]
    assert sizes == [20, 30, 30, 30, 30, 30]
    assert pop_sizes == [20] * 5
    assert set(told[0].operators) == {"init"}
    assert np.all(told[0].parents == -1)


def test_elites_survive_and_best_fitness_never_decreases() -> None:
    elitism = 6
    best = []

    def check(strategy: GA, before: Individuals, _batch: Individuals) -> None:
        top = before.ids[np.argsort(-before.fitness, kind="stable")[:elitism]]
        after = strategy.population()
        assert set(top) <= set(after.ids)
        np.testing.assert_array_equal(np.sort(after.ids[:elitism]), np.sort(top))
        best.append(after.fitness.max())

    drive(GA(batch_size=50, init_size=40, elitism=elitism), Sphere(dim=10), 15, 3, on_tell=check)
    assert len(best) == 14
    assert np.all(np.diff(best) >= 0)
    assert best[-1] > best[0]


@pytest.mark.parametrize(
    ("elitism", "batch_size", "init", "offspring", "expected"),
    [
        # Elitism 1: the best member (id 2) + the 3 best offspring (ids 5, 8, 7); id 0
        # (fitness 3) is discarded although fitter than the kept offspring id 7 (2.5).
        (1, 5, ([3, 1, 4, 2], None), ([0, 9, 1.5, 2.5, 7], None), [2, 5, 8, 7]),
        # Failed rows rank last whatever fitness they carry: id 2 ("unstable", 10) is no
        # elite, id 5 ("failed", NaN) is not kept.
        (
            2,
            5,
            ([3, 1, 10, 2], ["ok", "ok", "unstable", "ok"]),
            ([0, 9, 1.5, 2.5, 7], ["ok", "failed", "ok", "ok", "ok"]),
            [0, 3, 8, 7],
        ),
        # Elitism 0 is a pure (mu, lambda) GA: worse offspring replace everyone.
        (0, 5, ([3, 1, 4, 2], None), ([0, -1, -2, -3, -4], None), [4, 5, 6, 7]),
        # Only one member succeeded and lambda < mu: elite id 0, both offspring (best
        # first), then the best remaining member (ties keep the earliest row).
        (
            2,
            2,
            ([1, 8, 9, 7], ["ok", "failed", "unstable", "unstable"]),
            ([5, 6], None),
            [0, 5, 4, 1],
        ),
    ],
)
def test_replacement_rule_on_hand_checked_cases(
    elitism: int,
    batch_size: int,
    init: tuple[list[float], list[str] | None],
    offspring: tuple[list[float], list[str] | None],
    expected: list[int],
) -> None:
    strategy = GA(batch_size=batch_size, init_size=4, elitism=elitism, p_crossover=0.5)
    strategy.setup(LineTask(), np.random.SeedSequence(11))
    tell_values(strategy, strategy.ask(), 0, *init)
    tell_values(strategy, strategy.ask(), 4, *offspring)
    assert strategy.population().ids.tolist() == expected


@pytest.mark.parametrize("tournament_size", [1, 2, 4])
def test_tournament_selection_pressure(tournament_size: int) -> None:
    mu, lam = 100, 4000
    strategy = GA(batch_size=lam, init_size=mu, elitism=0, tournament_size=tournament_size)
    strategy.setup(LineTask(), np.random.SeedSequence(5))
    ranks = np.random.default_rng(0).permutation(mu).astype(float)  # fitness = rank
    tell_values(strategy, strategy.ask(), 0, list(ranks))
    parents = strategy.ask().parents
    chosen = parents[parents >= 0]
    observed = ranks[chosen].mean() / (mu - 1)
    expected = expected_tournament_rank(mu, tournament_size)
    # Standard error is about 0.25 / sqrt(4800) = 0.004.
    assert abs(observed - expected) < 0.025
    if tournament_size > 1:
        assert observed > 0.5 + 0.1


def test_parents_and_operators_are_consistent_on_object_genomes() -> None:
    task = TaggedTask()
    crossed = total = 0

    def check(strategy: GA, before: Individuals, batch: Individuals) -> None:
        nonlocal crossed, total
        assert batch.genomes.dtype == object and batch.genomes.shape == (50,)
        genome_of = dict(zip(before.ids.tolist(), before.genomes, strict=True))
        for genome, (a, b), op in zip(batch.genomes, batch.parents, batch.operators, strict=True):
            assert genome.op == "mutation"  # every child is mutated last
            assert a in genome_of
            if op == "mutation":
                assert b == -1
                assert genome.sources[0] is genome_of[a]
            else:
                assert op == "crossover"
                assert b in genome_of
                source = genome.sources[0]
                assert source.op == "crossover"
                assert source.sources[0] is genome_of[a]
                assert source.sources[1] is genome_of[b]
        crossed += int(np.sum(batch.operators == "crossover"))
        total += len(batch)

    drive(GA(batch_size=50, init_size=30, elitism=3, p_crossover=0.3), task, 41, 2, on_tell=check)
    assert total == 2000
    assert abs(crossed / total - 0.3) < 0.05  # binomial sd 0.01


@pytest.mark.parametrize(("p_crossover", "operator"), [(0.0, "mutation"), (1.0, "crossover")])
def test_crossover_probability_extremes(p_crossover: float, operator: str) -> None:
    told = drive(GA(batch_size=40, init_size=20, p_crossover=p_crossover), Sphere(dim=4), 3, 0)
    for batch in told[1:]:
        assert set(batch.operators) == {operator}
        assert np.all((batch.parents[:, 1] >= 0) == (operator == "crossover"))


def test_population_and_archive() -> None:
    task = Sphere(dim=10)
    strategy = GA(batch_size=60, init_size=50, elitism=5)
    told = drive(strategy, task, 4, 9)
    pop = strategy.population()
    assert isinstance(pop, Individuals) and len(pop) == 50
    for column in ("ids", "parents", "operators", "births", "fitness", "descriptors",
                   "status", "errors"):
        assert getattr(pop, column) is not None, column
    seen = Individuals.concat(told)
    assert set(pop.ids) <= set(seen.ids)
    archive = strategy.archive
    assert isinstance(archive, GridArchive)
    data = archive.data()
    assert set(data["id"]) <= set(pop.ids)
    cells = archive.index_of(pop.descriptors)
    assert len(archive) == len(np.unique(cells))
    assert float(data["objective"].max()) == pop.fitness.max()


def test_same_seed_same_run_whatever_ran_before() -> None:
    def run(seed: int | np.random.SeedSequence, **kw: Any) -> list[Individuals]:
        return drive(GA(batch_size=40, init_size=30, elitism=4), Sphere(dim=6), 6, seed, **kw)

    random.seed(1)
    first = run(7)
    other = run(8)  # another run in the same process
    assert not np.array_equal(first[0].genomes, other[0].genomes)
    assert not np.array_equal(first[-1].parents, other[-1].parents)
    random.seed(12345)
    random.random()
    again = run(7, between=lambda: [random.random() for _ in range(17)])
    assert_same_run(first, again)
    # The same SeedSequence object twice gives the same run too (it is never spawned).
    seq = np.random.SeedSequence(7)
    assert_same_run(run(seq), run(seq))
    assert_same_run(run(seq), first)


def test_run_leaves_the_global_random_state_untouched() -> None:
    random.seed(2024)
    state = random.getstate()
    drive(GA(batch_size=40, init_size=30), Sphere(dim=6), 5, 3)
    assert random.getstate() == state


def test_swapped_global_random_restores_on_exception() -> None:
    random.seed(3)
    outer = random.getstate()
    private, reference = random.Random(42), random.Random(42)
    with pytest.raises(KeyError), swapped_global_random(private):
        assert random.random() == reference.random()
        raise KeyError("boom")
    assert random.getstate() == outer
    assert private.getstate() == reference.getstate()  # advanced by exactly that draw


def test_failed_rows_never_in_archive_nor_elites() -> None:
    task = Sphere(dim=6)
    elitism = 8
    fail_rng = np.random.default_rng(123)
    failed_ids: set[int] = set()
    observed_failed_parents = expected_failed_parents = 0.0

    def evaluate(genomes: np.ndarray, ids: np.ndarray) -> tuple[Any, Any, Any]:
        e = task.evaluate(genomes)
        fitness, descriptors = e.fitness.copy(), e.descriptors.copy()
        status = np.full(len(ids), "ok", dtype=object)
        draw = fail_rng.random(len(ids))
        status[draw < 0.15] = "failed"
        status[(draw >= 0.15) & (draw < 0.3)] = "unstable"
        fitness[status == "failed"] = np.nan
        descriptors[status == "failed"] = np.nan
        fitness[status == "unstable"] = 1e6  # tempting, but must count as -inf
        failed_ids.update(ids[status != "ok"].tolist())
        return fitness, descriptors, status

    def check(strategy: GA, before: Individuals, batch: Individuals) -> None:
        nonlocal observed_failed_parents, expected_failed_parents
        pop = strategy.population()
        assert np.all(pop.status[:elitism] == "ok")
        assert not set(strategy.archive.data()["id"]) & failed_ids
        # Tournaments of 2: a failed member wins only against another failed member.
        share = float(np.mean(before.status != "ok"))
        parents = batch.parents[batch.parents >= 0]
        observed_failed_parents += float(np.isin(parents, list(failed_ids)).sum())
        expected_failed_parents += share**2 * len(parents)

    drive(GA(batch_size=100, init_size=80, elitism=elitism), task, 20, 4, evaluate, check)
    assert failed_ids
    sd = np.sqrt(expected_failed_parents)
    assert abs(observed_failed_parents - expected_failed_parents) < 5 * sd + 5


def test_all_failed_initial_population_recovers() -> None:
    task = Sphere(dim=4)
    calls = 0
    archive_sizes: list[int] = []

    def evaluate(genomes: np.ndarray, ids: np.ndarray) -> tuple[Any, Any, Any]:
        nonlocal calls
        calls += 1
        e = task.evaluate(genomes)
        n = len(ids)
        if calls == 1:
            return np.full(n, np.nan), np.full((n, 2), np.nan), np.full(n, "failed", object)
        return e.fitness, e.descriptors, np.full(n, "ok", dtype=object)

    strategy = GA(batch_size=20, init_size=20, elitism=2)
    drive(strategy, task, 3, 0, evaluate, between=lambda: archive_sizes.append(
        len(strategy.archive)))
    assert archive_sizes[0] == 0
    assert archive_sizes[-1] > 0
    assert np.all(strategy.population().status == "ok")


# Improvement within a small budget. Thresholds keep a margin below the values measured
# on seeds 0-9 (quoted in the comments); the tests check a few of those seeds.


def progress(task: Task, batches: int, seed: int) -> tuple[float, float, list[float], float]:
    """Best fitness and QD-score of the initial population, best per generation, final QD."""
    from qdmod.strategies.projection import project_population

    strategy = GA()
    best: list[float] = []
    told = drive(strategy, task, batches, seed,
                 on_tell=lambda s, _b, _t: best.append(float(s.population().fitness.max())))
    init = project_population(told[0], task.descriptor_space, task.representation)
    return (float(told[0].fitness.max()), float(init.stats.qd_score), best,
            float(strategy.archive.stats.qd_score))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_improves_best_fitness_and_qd_score_on_sphere(seed: int) -> None:
    init_best, init_qd, best, qd = progress(Sphere(dim=10), 20, seed)  # 4000 evaluations
    assert np.all(np.diff(best) >= 0)
    assert best[-1] > 99.5  # measured 99.74-99.89 (initial best 94.0-95.7)
    assert best[-1] - init_best > 3.0  # measured gain 4.23-5.82
    assert qd > 1.4 * init_qd  # measured ratio 1.67-2.19


def test_improves_best_fitness_and_qd_score_on_arm() -> None:
    # The arm's initial genomes (angles N(0, 0.1^2)) already sit at the mutation noise
    # floor near the optimum 0, so the best fitness improves slowly and not on every
    # seed; the QD-score grows fast as the population spreads over the grid.
    runs = [progress(Arm(dof=8), 100, seed) for seed in range(5)]  # 20 000 evaluations
    init_best = np.array([r[0] for r in runs])
    final_best = np.array([r[2][-1] for r in runs])
    for _, init_qd, best, qd in runs:
        assert np.all(np.diff(best) >= 0)
        assert qd > 1.8 * init_qd  # measured ratio 2.26-3.08
    # Mean gap to the optimum 0 shrinks by 67 % on seeds 0-4 (54 % on seeds 5-9).
    assert final_best.mean() > 0.6 * init_best.mean()
    assert np.sum(final_best > init_best) >= 3  # measured 4/5 (9/10 on seeds 0-9)
