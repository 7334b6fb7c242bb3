"""NSGA-II checkpoints as data: state_dict / load_state_dict continue a run bit for bit.

The strategies are driven directly (ask, evaluate with the real task, tell), their state
goes through a real state file (``allow_pickle=False``), and a fresh strategy loaded from
it must ask, rank and keep exactly what the original does. pymoo itself is compared too:
its counters and every individual it refers to.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.individuals import FAILED, OK, Individuals, object_array
from qdmod.state_encoding import StateError, read_state_file, write_state_file
from qdmod.strategies.nsga2 import NSGA2
from qdmod.strategies.nsga2_members import member_of
from qdmod.task import Task

SEED = 11


def make_task(name: str) -> Task:
    if name == "sphere":
        return qdmod.tasks.make("sphere", dim=4)
    return qdmod.tasks.make("surrogate")


class Loop:
    """Drives a strategy as the Optimizer does; ids and births continue across batches.

    ``fail(ids)`` marks rows whose evaluation fails (NaN values, status "failed", error
    text ``error``).
    """

    def __init__(self, strategy: NSGA2, task: Task, fail: Any = None,
                 error: str | None = None) -> None:
        self.strategy, self.task, self.fail, self.error = strategy, task, fail, error
        self.next_id = 0

    def step(self) -> Individuals:
        """One batch: returns what was asked, after telling it evaluated."""
        asked = self.strategy.ask()
        n = len(asked)
        batch = asked.with_(ids=np.arange(self.next_id, self.next_id + n),
                            births=np.full(n, self.next_id))
        e = self.task.evaluate(batch.genomes)
        fitness, descriptors = e.fitness.copy(), e.descriptors.copy()
        status = np.full(n, OK, dtype=object)
        errors = np.full(n, None, dtype=object)
        if self.fail is not None:
            failed = self.fail(batch.ids)
            fitness[failed], descriptors[failed] = np.nan, np.nan
            status[failed], errors[failed] = FAILED, self.error
        self.strategy.tell(batch.with_(fitness=fitness, descriptors=descriptors,
                                       status=status, errors=errors))
        self.next_id += n
        return asked

    def resumed(self, strategy: NSGA2) -> Loop:
        """The same loop, driving ``strategy`` from where this one is."""
        other = Loop(strategy, self.task, self.fail, self.error)
        other.next_id = self.next_id
        return other


def through_file(state: dict[str, Any], path: Path) -> dict[str, Any]:
    """``state`` written to a state file and read back (JSON plus arrays, no pickle)."""
    write_state_file(path, state)
    return read_state_file(path)


def genome_keys(genomes: np.ndarray, task: Task) -> list[Any]:
    """Genomes as comparable values: the bytes of array rows, the JSON of objects."""
    if np.dtype(task.representation.solution_dtype) == np.dtype(object):
        return [task.representation.serialize(g) for g in genomes]
    return [np.asarray(g).tobytes() for g in genomes]


def assert_same_batch(a: Individuals, b: Individuals, task: Task) -> None:
    assert genome_keys(a.genomes, task) == genome_keys(b.genomes, task)
    for name in ("parents", "operators", "ids", "births", "fitness", "descriptors", "status",
                 "errors"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)


def assert_same_strategy(a: NSGA2, b: NSGA2, task: Task) -> None:
    assert_same_batch(a.population(), b.population(), task)
    ea, eb = a.population_extras(), b.population_extras()
    assert ea.keys() == eb.keys()
    for key in ea:
        np.testing.assert_array_equal(ea[key], eb[key], err_msg=key)
    pd.testing.assert_frame_equal(a.archive.data(return_type="pandas"),
                                  b.archive.data(return_type="pandas"))


def pymoo_view(strategy: NSGA2, task: Task, clock: bool = True) -> dict[str, Any]:
    """What pymoo's NSGA-II holds, as comparable values.

    ``clock=False`` leaves out the wall-clock time pymoo notes at its first ask.
    """
    algorithm = strategy._algorithm

    def data(ind: Any) -> list[tuple[str, str]]:
        # rank and generation as ints, crowding as a float (the filler's 0.0 is a Python
        # float where pymoo's crowding distances are NumPy's: the same value)
        return sorted((k, repr(float(v) if k == "crowding" else v))
                      for k, v in ind.data.items())

    def individuals(pop: Any) -> Any:
        if pop is None:
            return None
        rows = []
        for ind in pop:
            m = member_of(ind)
            genome = genome_keys(strategy._variation.stack([m.genome]), task)[0]
            rows.append((
                genome, m.parents, m.operator, m.id, repr(m.fitness),
                None if m.descriptors is None else m.descriptors.tobytes(), m.ok,
                None if m.diversity is None else np.asarray(m.diversity).tobytes(),
                np.asarray(ind.F).tobytes(), data(ind),
                len(ind.evaluated), ind.G.size, ind.H.size,
            ))
        return rows

    return {
        "random_state": algorithm.random_state.bit_generator.state,
        "variation_rng": strategy._variation.rng.bit_generator.state,
        "seeds": None if algorithm.initialization.sampling.seeds is None
        else genome_keys(algorithm.initialization.sampling.seeds, task),
        "counters": (algorithm.n_iter, algorithm.n_gen, algorithm.is_initialized,
                     algorithm.evaluator.n_eval, algorithm.start_time if clock else None,
                     algorithm.termination.force_termination, algorithm.termination.perc,
                     algorithm.callback.is_initialized, algorithm.display.is_initialized,
                     algorithm.has_next()),
        "pop": individuals(algorithm.pop),
        "off": individuals(algorithm.off),
        "opt": individuals(algorithm.opt),
        # which of the last batch are the population's very individuals
        "off_in_pop": None if algorithm.off is None or algorithm.pop is None
        else [any(o is p for p in algorithm.pop) for o in algorithm.off],
    }


CASES = [
    # task, stale_diversity, eliminate_duplicates, failures
    ("sphere", False, False, False),
    ("sphere", True, False, False),
    ("sphere", False, True, True),
    ("surrogate", False, False, False),
    ("surrogate", True, True, False),
]


@pytest.mark.parametrize(("task_name", "stale", "duplicates", "failures"), CASES,
                         ids=["-".join(str(v) for v in case) for case in CASES])
@pytest.mark.parametrize("before", [0, 1, 3])
def test_a_loaded_state_continues_bit_for_bit(task_name: str, stale: bool, duplicates: bool,
                                              failures: bool, before: int,
                                              tmp_path: Path) -> None:
    task = make_task(task_name)
    params = dict(batch_size=7, init_size=9, stale_diversity=stale,
                  eliminate_duplicates=duplicates)
    fail = (lambda ids: ids % 6 == 1) if failures else None
    original = NSGA2(**params)
    original.setup(task, np.random.SeedSequence(SEED))
    loop = Loop(original, task, fail)
    for _ in range(before):
        loop.step()

    state = through_file(original.state_dict(), tmp_path / "state.npz")
    restored = NSGA2(**params)
    # another seed: every generator must come from the state
    restored.setup(task, np.random.SeedSequence(SEED + 1))
    restored.load_state_dict(state)
    assert pymoo_view(restored, task) == pymoo_view(original, task)
    if before:
        assert_same_strategy(original, restored, task)

    other = loop.resumed(restored)
    for _ in range(4):
        assert_same_batch(loop.step(), other.step(), task)
        assert_same_strategy(original, restored, task)
    # the same but for the clock when a state before the first batch was loaded
    assert pymoo_view(restored, task, clock=bool(before)) == pymoo_view(original, task,
                                                                        clock=bool(before))
    if stale:
        diversities = [member_of(ind).diversity for ind in restored._algorithm.pop]
        assert all(d is not None for d in diversities)


def test_failed_rows_of_the_population_keep_their_error_text(tmp_path: Path) -> None:
    task = make_task("sphere")
    original = NSGA2(batch_size=6, init_size=8)
    original.setup(task, np.random.SeedSequence(SEED))
    Loop(original, task, fail=lambda ids: ids % 4 == 1, error="boom").step()
    assert "boom" in list(original.population().errors)  # fewer than 8 succeeded
    restored = NSGA2(batch_size=6, init_size=8)
    restored.setup(task, np.random.SeedSequence(SEED))
    restored.load_state_dict(through_file(original.state_dict(), tmp_path / "state.npz"))
    np.testing.assert_array_equal(restored.population().errors, original.population().errors)


def test_the_state_of_a_seeded_run_before_its_first_batch_keeps_the_seeds(
        tmp_path: Path) -> None:
    task = make_task("sphere")
    seeds = np.random.default_rng(2).uniform(-1, 1, size=(5, 4))
    original = NSGA2(batch_size=6, init_size=8)
    original.seed_population(seeds)
    original.setup(task, np.random.SeedSequence(SEED))
    state = through_file(original.state_dict(), tmp_path / "state.npz")

    restored = NSGA2(batch_size=6, init_size=8)  # not seeded: the state brings the seeds
    restored.setup(task, np.random.SeedSequence(SEED))
    restored.load_state_dict(state)
    loop, other = Loop(original, task), Loop(restored, task)
    first = other.step()
    assert_same_batch(loop.step(), first, task)
    np.testing.assert_array_equal(first.genomes, seeds[np.arange(8) % 5])
    for _ in range(2):
        assert_same_batch(loop.step(), other.step(), task)
    assert_same_strategy(original, restored, task)


def test_a_state_taken_after_the_seeds_were_used_does_not_reuse_them(tmp_path: Path) -> None:
    task = make_task("sphere")
    seeds = np.random.default_rng(2).uniform(-1, 1, size=(8, 4))
    original = NSGA2(batch_size=6, init_size=8)
    original.seed_population(seeds)
    original.setup(task, np.random.SeedSequence(SEED))
    loop = Loop(original, task)
    loop.step()
    state = through_file(original.state_dict(), tmp_path / "state.npz")
    assert state["sampling_seeds"] is None
    restored = NSGA2(batch_size=6, init_size=8)
    restored.setup(task, np.random.SeedSequence(SEED))
    restored.load_state_dict(state)
    assert restored._algorithm.initialization.sampling.seeds is None
    other = loop.resumed(restored)
    for _ in range(3):
        assert_same_batch(loop.step(), other.step(), task)


@pytest.mark.parametrize("task_name", ["sphere", "surrogate"])
def test_an_optimizer_resumed_from_its_checkpoint_ends_as_an_uninterrupted_run(
        task_name: str, tmp_path: Path) -> None:
    kwargs = dict(strategy="nsga2", seed=3, strategy_params=dict(batch_size=10, init_size=10))
    first = qdmod.Optimizer(task=make_task(task_name), **kwargs, run_dir=tmp_path / "cut",
                            checkpoint_every=2)
    first.run(60)
    first.close()
    resumed = qdmod.Optimizer.resume(tmp_path / "cut")
    assert resumed.evaluations == 60
    cut = resumed.run(100)
    cut_population = resumed.population()
    resumed.close()

    whole = qdmod.Optimizer(task=make_task(task_name), **kwargs, run_dir=tmp_path / "whole")
    full = whole.run(100)
    full_population = whole.population()
    whole.close()

    pd.testing.assert_frame_equal(cut.metrics.drop(columns="elapsed_s"),
                                  full.metrics.drop(columns="elapsed_s"))
    pd.testing.assert_frame_equal(cut_population.drop(columns="genome"),
                                  full_population.drop(columns="genome"))
    task = make_task(task_name)
    assert genome_keys(object_array(list(cut_population["genome"])), task) == \
        genome_keys(object_array(list(full_population["genome"])), task)
    pd.testing.assert_frame_equal(cut.population.drop(columns="genome"),
                                  full.population.drop(columns="genome"))


def nested_delete(state: dict[str, Any], path: tuple[str, ...]) -> dict[str, Any]:
    broken = copy.deepcopy(state)
    node = broken
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    return broken


@pytest.fixture(scope="module")
def told_state() -> dict[str, Any]:
    task = make_task("sphere")
    strategy = NSGA2(batch_size=6, init_size=8)
    strategy.setup(task, np.random.SeedSequence(SEED))
    loop = Loop(strategy, task)
    for _ in range(2):
        loop.step()
    return strategy.state_dict()


def fresh(init_size: int = 8) -> NSGA2:
    strategy = NSGA2(batch_size=6, init_size=init_size)
    strategy.setup(make_task("sphere"), np.random.SeedSequence(SEED))
    return strategy


@pytest.mark.parametrize("path", [
    ("population",), ("initial_genomes",), ("rng",), ("sampling_seeds",), ("pymoo",),
    ("pymoo", "random_state"), ("pymoo", "n_iter"), ("pymoo", "is_initialized"),
    ("pymoo", "termination_perc"), ("pymoo", "off"), ("pymoo", "opt"),
    ("pymoo", "other_genomes"), ("pymoo", "individuals"), ("pymoo", "individuals", "F"),
    ("pymoo", "individuals", "ids"), ("pymoo", "individuals", "diversity"),
    ("pymoo", "individuals", "data", "rank"), ("pymoo", "individuals", "data", "crowding",
                                               "present"),
], ids=".".join)
def test_a_state_missing_an_entry_is_a_state_error_naming_it(told_state, path) -> None:
    strategy = fresh()
    with pytest.raises(StateError, match=re.escape(repr(".".join(path)))):
        strategy.load_state_dict(nested_delete(told_state, path))
    # the strategy is left as setup made it
    assert len(strategy.population()) == 0
    assert strategy._algorithm.pop is None


@pytest.mark.parametrize(("path", "value"), [
    (("pymoo", "n_iter"), "3"),
    (("pymoo", "is_initialized"), 1),
    (("pymoo", "off"), np.array([0, 99])),
    (("pymoo", "individuals", "F"), np.zeros((3, 3))),
    # operators that are not strings, in a column of the right shape
    (("pymoo", "individuals", "operators"), lambda old: np.full(len(old), 1, dtype=object)),
])
def test_a_malformed_entry_is_a_state_error_naming_it(told_state, path, value) -> None:
    broken = copy.deepcopy(told_state)
    node = broken
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value(node[path[-1]]) if callable(value) else value
    with pytest.raises(StateError, match=path[-1]):
        fresh().load_state_dict(broken)


def test_a_state_for_another_population_size_is_a_state_error(told_state) -> None:
    with pytest.raises(StateError, match="init_size"):
        fresh(init_size=5).load_state_dict(told_state)


def test_a_random_state_that_is_not_one_is_a_state_error(told_state) -> None:
    broken = copy.deepcopy(told_state)
    broken["pymoo"]["random_state"] = {"bit_generator": "os.system"}
    with pytest.raises(StateError, match="bit generator"):
        fresh().load_state_dict(broken)


def test_the_state_is_taken_between_batches_only() -> None:
    strategy = fresh()
    strategy.ask()
    with pytest.raises(RuntimeError, match="between batches"):
        strategy.state_dict()
