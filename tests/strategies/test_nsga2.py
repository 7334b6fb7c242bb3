"""NSGA-II (MOFD) strategy: real pymoo, real tasks, driven by a small local loop."""

from __future__ import annotations

import math
import random
import warnings
from typing import Any

import numpy as np
import pytest

from qdmod.descriptor_space import DescriptorSpace
from qdmod.individuals import FAILED, NO_PARENT, OK, Individuals
from qdmod.representation import ObjectRepresentation
from qdmod.strategies import make_strategy, strategy_class
from qdmod.strategies.nsga2 import NSGA2, diversity
from qdmod.task import Task
from qdmod.tasks import Arm, Sphere


class IntTuples(ObjectRepresentation):
    """Tuples of ``length`` ints in ``[0, values)``: a small space where genomes repeat.

    Mutation moves one coordinate by -1 or +1 (clipped, so it can return its input);
    crossover takes each coordinate from either parent.
    """

    def __init__(self, length: int, values: int) -> None:
        self.length = length
        self.values = values

    def random_one(self, rng: np.random.Generator) -> tuple[int, ...]:
        return tuple(int(v) for v in rng.integers(0, self.values, self.length))

    def mutate_one(self, genome: tuple[int, ...], rng: np.random.Generator) -> tuple[int, ...]:
        out = list(genome)
        i = int(rng.integers(self.length))
        out[i] = int(np.clip(out[i] + rng.choice([-1, 1]), 0, self.values - 1))
        return tuple(out)

    def crossover_one(
        self, first: tuple[int, ...], second: tuple[int, ...], rng: np.random.Generator
    ) -> tuple[int, ...]:
        take_first = rng.random(self.length) < 0.5
        return tuple(a if t else b for a, b, t in zip(first, second, take_first, strict=True))


class Lattice(Task):
    """Object genomes (int tuples); fitness is their sum, descriptors the first two ints."""

    name = "lattice"

    def __init__(self, length: int = 3, values: int = 5) -> None:
        self.representation = IntTuples(length, values)
        d = min(2, length)
        self.descriptor_space = DescriptorSpace.uniform(
            [f"x{j}" for j in range(d)], -0.5, values - 0.5, values
        )

    def evaluate_one(self, genome: tuple[int, ...]) -> tuple[float, np.ndarray]:
        d = self.descriptor_space.dim
        return float(sum(genome)), np.array(genome[:d], dtype=np.float64)

    def __repr__(self) -> str:
        return "Lattice()"


def drive(
    strategy: NSGA2,
    task: Task,
    batches: int,
    seed: int | np.random.SeedSequence,
    fail: Any = None,
    on_batch: Any = None,
    after_tell: Any = None,
) -> list[Individuals]:
    """Runs ask -> evaluate -> tell as the Optimizer will; returns the told batches.

    ``fail(ids)`` gives a mask of rows whose evaluation fails; ``on_batch(asked,
    population_before)`` is called after every ask and ``after_tell(told, k)`` after the
    ``k``-th tell.
    """
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    strategy.setup(task, seq)
    next_id = evals = 0
    told = []
    for _ in range(batches):
        before = strategy.population()
        b = strategy.ask()
        n = len(b)
        if on_batch is not None:
            on_batch(b, before)
        b = b.with_(ids=np.arange(next_id, next_id + n), births=np.full(n, evals))
        e = task.evaluate(b.genomes)
        fitness, descriptors = e.fitness.copy(), e.descriptors.copy()
        status = np.full(n, OK, dtype=object)
        errors = np.full(n, None, dtype=object)
        if fail is not None:
            failed = fail(b.ids)
            fitness[failed] = np.nan
            descriptors[failed] = np.nan
            status[failed] = FAILED
            errors[failed] = "boom"
        b = b.with_(fitness=fitness, descriptors=descriptors, status=status, errors=errors)
        strategy.tell(b)
        if after_tell is not None:
            after_tell(b, len(told))
        told.append(b)
        next_id += n
        evals += n
    return told


# --- diversity ---------------------------------------------------------------------


def test_diversity_matches_hand_computation() -> None:
    descriptors = np.array([[0.0, 1.0], [1.0, 1.0], [3.0, -1.0]])

    def term(a: float, b: float) -> float:
        return 1.0 - math.exp(-abs(a - b))

    expected = [
        [(term(x[j], descriptors[0, j]) + term(x[j], descriptors[1, j])
          + term(x[j], descriptors[2, j])) / 3 for j in range(2)]
        for x in descriptors
    ]
    np.testing.assert_allclose(diversity(descriptors), expected, rtol=1e-12)
    # first column by hand: row 0 sees distances 0, 1, 3
    assert diversity(descriptors)[0, 0] == pytest.approx(
        ((1 - math.exp(-1)) + (1 - math.exp(-3))) / 3
    )


def test_diversity_grows_with_distance_and_edge_cases() -> None:
    near = diversity(np.array([[0.0], [1.0]]))
    far = diversity(np.array([[0.0], [2.0]]))
    assert np.all(far > near) and np.all(near > 0)
    assert np.all(diversity(np.array([[5.0, 5.0], [5.0, 5.0]])) == 0)
    assert diversity(np.array([[1.0, 2.0]])).tolist() == [[0.0, 0.0]]
    assert diversity(np.empty((0, 3))).shape == (0, 3)
    with pytest.raises(ValueError, match="shape"):
        diversity(np.zeros(3))


# --- protocol ----------------------------------------------------------------------


def test_registered_under_nsga2_and_mofd() -> None:
    assert strategy_class("nsga2") is NSGA2
    assert strategy_class("MOFD") is NSGA2
    strategy = make_strategy("mofd", batch_size=10, init_size=20)
    assert isinstance(strategy, NSGA2)
    assert strategy.params() == {
        "batch_size": 10, "init_size": 20, "p_crossover": 0.2, "eliminate_duplicates": False,
        "stale_diversity": False,
    }


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("batch_size", 0),
        ("init_size", -3),
        ("init_size", 2.5),
        ("p_crossover", -0.1),
        ("p_crossover", 1.5),
        ("p_crossover", "0.2"),
        ("p_crossover", float("nan")),
        ("eliminate_duplicates", "yes"),
        ("stale_diversity", 1),
    ],
)
def test_invalid_parameters_raise_in_setup(name: str, value: Any) -> None:
    strategy = NSGA2(**{name: value})  # the constructor only stores
    # qdmod's rule: a non-integer (2.5) for an integer is a TypeError.
    wrong_type = name in ("batch_size", "init_size") and not isinstance(value, int)
    with pytest.raises(TypeError if wrong_type else ValueError, match=name):
        strategy.setup(Sphere(dim=4), np.random.SeedSequence(0))


def test_ask_twice_and_tell_misuse_raise() -> None:
    task = Sphere(dim=4)
    strategy = NSGA2(batch_size=5, init_size=8)
    with pytest.raises(RuntimeError, match="setup"):
        strategy.ask()
    strategy.setup(task, np.random.SeedSequence(0))
    with pytest.raises(RuntimeError, match="tell"):
        strategy.tell(strategy.population())
    batch = strategy.ask()
    with pytest.raises(RuntimeError, match="ask"):
        strategy.ask()
    with pytest.raises(ValueError, match="evaluated"):
        strategy.tell(batch)
    with pytest.raises(ValueError, match="rows"):
        strategy.tell(batch.take(slice(0, 3)))


def test_population_and_archive_before_first_tell_are_empty() -> None:
    strategy = NSGA2(batch_size=5, init_size=8)
    strategy.setup(Sphere(dim=4), np.random.SeedSequence(0))
    assert len(strategy.population()) == 0
    assert strategy.population().genomes.shape == (0, 4)
    assert len(strategy.archive) == 0
    assert all(len(v) == 0 for v in strategy.population_extras().values())


# --- batches -----------------------------------------------------------------------


def test_every_batch_has_the_configured_size() -> None:
    sizes: list[int] = []
    drive(
        NSGA2(batch_size=17, init_size=30), Sphere(dim=6), 8, 1,
        on_batch=lambda b, _: sizes.append(len(b)),
    )
    assert sizes == [30] + [17] * 7


def test_eliminate_duplicates_keeps_batch_sizes_and_drops_repeats() -> None:
    # 125 genomes: 40 random ones repeat (pymoo's first batch comes back 31-38 long for
    # seeds 0-2 and is refilled), and so do mutants
    task = Lattice(length=3, values=5)
    seen: list[int] = []

    def check(batch: Individuals, before: Individuals) -> None:
        seen.append(len(batch))
        genomes = list(batch.genomes)
        assert len(set(genomes)) == len(genomes)
        assert not set(genomes) & set(before.genomes)

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        drive(NSGA2(batch_size=10, init_size=40, eliminate_duplicates=True), task, 10, 1,
              on_batch=check)
    assert seen == [40] + [10] * 9
    # without elimination the same task does produce repeats
    repeats = []
    drive(NSGA2(batch_size=10, init_size=40), task, 10, 1,
          on_batch=lambda b, p: repeats.append(len(set(b.genomes) & set(p.genomes))))
    assert sum(repeats) > 0


def test_exhausted_genome_space_still_gives_full_batches() -> None:
    task = Lattice(length=1, values=5)  # only 5 distinct genomes
    sizes: list[int] = []
    with pytest.warns(RuntimeWarning, match="distinct"):
        drive(NSGA2(batch_size=4, init_size=8, eliminate_duplicates=True), task, 3, 0,
              on_batch=lambda b, _: sizes.append(len(b)))
    assert sizes == [8, 4, 4]


# --- lineage -----------------------------------------------------------------------


def test_parents_and_operators_are_consistent() -> None:
    task = Lattice(length=6, values=20)
    counts = {"init": 0, "mutation": 0, "crossover": 0}

    def check(batch: Individuals, before: Individuals) -> None:
        genome_of = dict(zip(before.ids.tolist(), before.genomes, strict=True))
        for genome, (a, b), op in zip(batch.genomes, batch.parents, batch.operators,
                                      strict=True):
            counts[op] += 1
            if op == "init":
                assert (a, b) == (NO_PARENT, NO_PARENT) and not genome_of
            elif op == "mutation":
                assert a in genome_of and b == NO_PARENT
                # a mutant moves one coordinate of its parent by at most one
                assert np.abs(np.subtract(genome, genome_of[a])).sum() <= 1
            else:
                assert op == "crossover" and a in genome_of and b in genome_of
                # each coordinate from either parent, then one mutated coordinate
                foreign = [g not in (x, y) for g, x, y in
                           zip(genome, genome_of[a], genome_of[b], strict=True)]
                assert sum(foreign) <= 1

    strategy = NSGA2(batch_size=50, init_size=40, p_crossover=0.5)
    drive(strategy, task, 8, 3, on_batch=check)
    assert counts["init"] == 40
    assert counts["mutation"] + counts["crossover"] == 7 * 50
    assert 0.35 < counts["crossover"] / (7 * 50) < 0.65
    # the population's rows keep their lineage
    pop = strategy.population()
    assert set(pop.operators) <= {"init", "mutation", "crossover"}
    assert np.all((pop.operators == "crossover") == (pop.parents[:, 1] != NO_PARENT))


@pytest.mark.parametrize(("p", "operator"), [(0.0, "mutation"), (1.0, "crossover")])
def test_crossover_probability_extremes(p: float, operator: str) -> None:
    told = drive(NSGA2(batch_size=20, init_size=20, p_crossover=p), Sphere(dim=4), 4, 0)
    assert all(set(b.operators) == {operator} for b in told[1:])


# --- reproducibility ---------------------------------------------------------------


def run_fitness(seed: int | np.random.SeedSequence) -> tuple[np.ndarray, np.ndarray]:
    told = drive(NSGA2(batch_size=30, init_size=40), Sphere(dim=10), 6, seed)
    return (np.concatenate([b.fitness for b in told]),
            np.concatenate([b.genomes for b in told]))


def test_same_seed_same_run_bit_for_bit() -> None:
    np_state, py_state = np.random.get_state(), random.getstate()  # noqa: NPY002
    first_fitness, first_genomes = run_fitness(7)
    other_fitness, _ = run_fitness(8)
    again_fitness, again_genomes = run_fitness(7)
    assert np.array_equal(first_fitness, again_fitness)
    assert np.array_equal(first_genomes, again_genomes)
    assert not np.array_equal(first_fitness, other_fitness)
    # the same SeedSequence object twice: it is read, not consumed
    seq = np.random.SeedSequence(7)
    assert np.array_equal(run_fitness(seq)[0], run_fitness(seq)[0])
    assert np.array_equal(run_fitness(seq)[0], first_fitness)
    # numpy's and Python's global generators are left alone
    assert random.getstate() == py_state
    after = np.random.get_state()  # noqa: NPY002
    assert after[0] == np_state[0] and np.array_equal(after[1], np_state[1])
    assert after[2:] == np_state[2:]


def test_diversity_is_recomputed_over_parents_and_offspring() -> None:
    task = Arm(dof=4, resolution=10)
    strategy = NSGA2(batch_size=30, init_size=20)
    before: list[Individuals] = []

    def check(told: Individuals, k: int) -> None:
        merged = told if k == 0 else Individuals.concat([before[-1], told])
        by_id = dict(zip(merged.ids.tolist(), diversity(merged.descriptors), strict=True))
        pop, extras = strategy.population(), strategy.population_extras()
        assert len(pop) == 20
        for j, name in enumerate(task.descriptor_space.names):
            expected = [by_id[i][j] for i in pop.ids.tolist()]
            np.testing.assert_allclose(extras[f"diversity_{name}"], expected, rtol=1e-12)

    drive(strategy, task, 6, 4, on_batch=lambda b, p: before.append(p), after_tell=check)


def test_stale_diversity_keeps_each_members_first_value() -> None:
    """The ablation of the original framework's defect: a member's diversity is the one
    computed over the merged set of the first survival it took part in, never updated."""
    task = Arm(dof=4, resolution=10)
    strategy = NSGA2(batch_size=30, init_size=20, stale_diversity=True)
    first_value: dict[int, np.ndarray] = {}
    before: list[Individuals] = []
    stale_rows = 0

    def check(told: Individuals, k: int) -> None:
        nonlocal stale_rows
        merged = told if k == 0 else Individuals.concat([before[-1], told])
        fresh = dict(zip(merged.ids.tolist(), diversity(merged.descriptors), strict=True))
        for i in told.ids.tolist():  # newcomers: computed over this survival's merged set
            first_value[i] = fresh[i]
        pop, extras = strategy.population(), strategy.population_extras()
        for row, i in enumerate(pop.ids.tolist()):
            kept = [extras[f"diversity_{name}"][row] for name in task.descriptor_space.names]
            np.testing.assert_allclose(kept, first_value[i], rtol=1e-12)
            stale_rows += not np.allclose(kept, fresh[i], rtol=1e-9)

    drive(strategy, task, 8, 4, on_batch=lambda b, p: before.append(p), after_tell=check)
    assert stale_rows > 0  # the kept values really differ from the recomputed ones


def test_stale_diversity_is_off_by_default_and_changes_the_search() -> None:
    assert NSGA2().stale_diversity is False
    task = Arm(dof=4, resolution=10)
    runs = [drive(NSGA2(batch_size=30, init_size=20, stale_diversity=stale), task, 10, 3)
            for stale in (False, True, False)]
    genomes = [np.concatenate([b.genomes for b in told]) for told in runs]
    assert np.array_equal(genomes[0], genomes[2])
    assert not np.array_equal(genomes[0], genomes[1])


# --- failures ----------------------------------------------------------------------


def test_failed_rows_rank_worst_and_never_reach_the_archive() -> None:
    task = Sphere(dim=6)
    strategy = NSGA2(batch_size=40, init_size=40)
    failed_ids: set[int] = set()

    def fail(ids: np.ndarray) -> np.ndarray:
        mask = ids % 4 == 0
        failed_ids.update(ids[mask].tolist())
        return mask

    told = drive(strategy, task, 1, 5, fail=fail)
    pop, extras = strategy.population(), strategy.population_extras()
    bad = pop.status != OK
    assert bad.sum() == 10  # the whole initial batch survives the first ranking
    assert extras["rank"][bad].min() > extras["rank"][~bad].max()
    assert np.all(extras["crowding"][bad] == 0)
    # diversity is computed over the successful rows only
    ok_rows = told[0].take(told[0].ok)
    by_id = dict(zip(ok_rows.ids.tolist(), diversity(ok_rows.descriptors), strict=True))
    for j, name in enumerate(task.descriptor_space.names):
        column = extras[f"diversity_{name}"]
        assert np.all(np.isnan(column[bad]))
        expected = [by_id[i][j] for i in pop.ids[~bad]]
        np.testing.assert_allclose(column[~bad], expected, rtol=1e-12)
    assert not set(strategy.archive.data("id").tolist()) & failed_ids

    tells = []

    def check(told: Individuals, k: int) -> None:
        tells.append(k)
        archived = set(strategy.archive.data("id").tolist())
        assert archived and not archived & failed_ids
        if k >= 1:  # from the second ranking on there are enough successes to fill
            assert np.all(strategy.population().status == OK)

    drive(strategy, task, 6, 5, fail=fail, after_tell=check)
    assert tells == list(range(6))


def test_all_failed_batch_keeps_running() -> None:
    strategy = NSGA2(batch_size=10, init_size=10)
    told = drive(strategy, Sphere(dim=4), 3, 0, fail=lambda ids: ids < 10)
    assert [len(b) for b in told] == [10, 10, 10]
    assert len(strategy.archive) > 0 and np.all(strategy.population().status == OK)


# --- optimisation ------------------------------------------------------------------


def progress(task: Task, seed: int, batches: int = 21) -> list[tuple[float, float]]:
    """(best fitness, QD-score) of the population after each tell, batches of 100."""
    strategy = NSGA2(batch_size=100, init_size=100)
    strategy.setup(task, np.random.SeedSequence(seed))
    out = []
    for k in range(batches):
        b = strategy.ask()
        n = len(b)
        e = task.evaluate(b.genomes)
        strategy.tell(b.with_(
            ids=np.arange(k * n, (k + 1) * n), births=np.full(n, k * n),
            fitness=e.fitness, descriptors=e.descriptors,
            status=np.full(n, OK, dtype=object), errors=np.full(n, None, dtype=object),
        ))
        out.append((float(strategy.population().fitness.max()),
                    float(strategy.archive.stats.qd_score)))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_improves_on_sphere(seed: int) -> None:
    # measured over seeds 0-9: best 93.6-95.2 -> 99.24-99.70; QD 4564-5409 -> 7907-8706
    history = progress(Sphere(dim=10), seed)
    (best0, qd0), (best, qd) = history[0], history[-1]
    assert best > 98.5 and best - best0 > 3.0
    assert qd > 7000 and qd / qd0 > 1.3
    bests = [b for b, _ in history]
    assert bests == sorted(bests)  # the fittest individual is never lost


@pytest.mark.parametrize("seed", [0, 1])
def test_improves_on_arm(seed: int) -> None:
    # measured over seeds 0-9: QD 207-256 -> 699-872 (x2.95-x4.06); best fitness
    # starts within 0.002 of the optimum 0 and never decreases
    history = progress(Arm(dof=8), seed)
    (_, qd0), (_, qd) = history[0], history[-1]
    assert qd > 550 and qd / qd0 > 2.2
    bests = [b for b, _ in history]
    assert bests == sorted(bests)
