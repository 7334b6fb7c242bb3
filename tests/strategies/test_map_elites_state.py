"""MAP-Elites' state_dict / load_state_dict: a restored strategy continues bit for bit."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qdmod
from qdmod.individuals import Individuals
from qdmod.state_encoding import StateError, read_state_file, write_state_file
from qdmod.strategies import MapElites
from qdmod.task import Task

PARAMS = {"batch_size": 12, "init_size": 15, "p_crossover": 0.3}


def sphere() -> Task:
    return qdmod.tasks.make("sphere", dim=4)


def robot() -> Task:
    return qdmod.tasks.make("surrogate-locomotion")


TASKS = {"sphere": sphere, "robot": robot}


class Driver:
    """Asks, evaluates and tells like the Optimizer; some rows fail on purpose."""

    def __init__(self, strategy: MapElites, task: Task) -> None:
        self.strategy, self.task = strategy, task
        self.next_id = 0

    def step(self) -> Individuals:
        asked = self.strategy.ask()
        n = len(asked)
        evaluated = self.task.evaluate(asked.genomes)
        ids = np.arange(self.next_id, self.next_id + n, dtype=np.int64)
        status = np.where(ids % 7 == 3, "failed", "ok").astype(object)
        fitness = np.where(status == "ok", np.asarray(evaluated.fitness, dtype=np.float64),
                           np.nan)
        told = asked.with_(ids=ids, births=np.full(n, self.next_id, dtype=np.int64),
                           fitness=fitness,
                           descriptors=np.asarray(evaluated.descriptors, dtype=np.float64),
                           status=status,
                           errors=np.where(status == "ok", None, "injected").astype(object))
        self.strategy.tell(told)
        self.next_id += n
        return asked


def texts(task: Task, genomes: np.ndarray) -> list[str]:
    rep = task.representation
    return [rep.serialize(g) for g in genomes]


def assert_same_batch(task: Task, a: Individuals, b: Individuals) -> None:
    assert texts(task, a.genomes) == texts(task, b.genomes)
    if a.genomes.dtype != object:
        assert a.genomes.tobytes() == b.genomes.tobytes()
    np.testing.assert_array_equal(a.parents, b.parents)
    assert a.operators.tolist() == b.operators.tolist()


def assert_same_strategy(task: Task, a: MapElites, b: MapElites) -> None:
    pa, pb = a.population(), b.population()
    assert texts(task, pa.genomes) == texts(task, pb.genomes)
    for name in ("parents", "ids", "births", "fitness", "descriptors"):
        x, y = getattr(pa, name), getattr(pb, name)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
    assert pa.operators.tolist() == pb.operators.tolist()
    ea, eb = a.population_extras(), b.population_extras()
    assert list(ea) == list(eb) == ["curiosity"]
    assert ea["curiosity"].tobytes() == eb["curiosity"].tobytes()
    assert a.emitter.curiosity.tobytes() == b.emitter.curiosity.tobytes()
    for x, y in zip(a.membership_changes(), b.membership_changes(), strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y)
    assert a.archive.stats == b.archive.stats
    assert a.archive.stats.qd_score.tobytes() == b.archive.stats.qd_score.tobytes()
    assert a.archive._rng.bit_generator.state == b.archive._rng.bit_generator.state


def through_file(tmp_path: Path, state: Any) -> Any:
    path = tmp_path / "strategy.npz"
    write_state_file(path, state)
    return read_state_file(path)


def restored(task: Task, state: Any, params: dict[str, Any] | None = None) -> MapElites:
    """A fresh strategy, set up with another seed (every generator must come from state)."""
    fresh = MapElites(**(params or PARAMS))
    fresh.setup(task, np.random.SeedSequence(999))
    fresh.load_state_dict(state)
    return fresh


@pytest.mark.parametrize("kind", sorted(TASKS))
@pytest.mark.parametrize("before", [0, 1, 4])
def test_a_restored_strategy_continues_bit_for_bit(kind: str, before: int,
                                                   tmp_path: Path) -> None:
    task = TASKS[kind]()
    original = MapElites(**PARAMS)
    original.setup(task, np.random.SeedSequence(3))
    first = Driver(original, task)
    for _ in range(before):
        first.step()
    copy = restored(task, through_file(tmp_path, original.state_dict()))
    second = Driver(copy, task)
    second.next_id = first.next_id
    if before:
        assert_same_strategy(task, original, copy)
    for _ in range(5):
        assert_same_batch(task, first.step(), second.step())
        assert_same_strategy(task, original, copy)
    assert len(original.archive) > 5


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_seeded_genomes_pending_at_setup_are_part_of_the_state(kind: str,
                                                               tmp_path: Path) -> None:
    task = TASKS[kind]()
    seeds = task.representation.random(4, np.random.default_rng(11))
    original = MapElites(**PARAMS)
    original.seed_population(seeds)
    original.setup(task, np.random.SeedSequence(3))
    copy = restored(task, through_file(tmp_path, original.state_dict()))  # not seeded
    first, second = Driver(original, task), Driver(copy, task)
    batch = first.step()
    assert_same_batch(task, batch, second.step())
    assert texts(task, batch.genomes) == texts(task, seeds[np.arange(15) % 4])
    for _ in range(3):
        assert_same_batch(task, first.step(), second.step())
    assert_same_strategy(task, original, copy)


def test_selection_by_curiosity_and_uniform_both_restore(tmp_path: Path) -> None:
    task = sphere()
    for selection in ("curiosity", "uniform"):
        params = dict(PARAMS, selection=selection, tournament_size=3)
        original = MapElites(**params)
        original.setup(task, np.random.SeedSequence(8))
        first = Driver(original, task)
        for _ in range(3):
            first.step()
        copy = restored(task, through_file(tmp_path, original.state_dict()), params)
        second = Driver(copy, task)
        second.next_id = first.next_id
        for _ in range(3):
            assert_same_batch(task, first.step(), second.step())
        assert_same_strategy(task, original, copy)


def two_batches_in(task: Task) -> tuple[MapElites, Driver]:
    """MAP-Elites set up with seed 3 on ``task`` after two batches, and its driver."""
    original = MapElites(**PARAMS)
    original.setup(task, np.random.SeedSequence(3))
    driver = Driver(original, task)
    driver.step()
    driver.step()
    return original, driver


def test_the_state_is_a_snapshot() -> None:
    task = sphere()
    original, driver = two_batches_in(task)
    state = original.state_dict()
    copy = restored(task, state)
    saved = (state["emitter"]["curiosity"].copy(), state["archive"]["fields"]["objective"].copy())
    for _ in range(3):
        driver.step()
    other = Driver(copy, task)
    other.next_id = 999
    other.step()
    assert state["emitter"]["curiosity"].tobytes() == saved[0].tobytes()
    assert state["archive"]["fields"]["objective"].tobytes() == saved[1].tobytes()


def test_protocol_misuse_raises() -> None:
    task = sphere()
    strategy = MapElites(**PARAMS)
    with pytest.raises(RuntimeError, match="setup"):
        strategy.state_dict()
    with pytest.raises(RuntimeError, match="setup"):
        strategy.load_state_dict({})
    strategy.setup(task, np.random.SeedSequence(0))
    state = strategy.state_dict()
    strategy.ask()
    with pytest.raises(RuntimeError, match="asked but not told"):
        strategy.state_dict()
    with pytest.raises(RuntimeError, match="asked but not told"):
        strategy.load_state_dict(state)


def without(state: dict[str, Any], *path: str) -> dict[str, Any]:
    out = dict(state)
    node = out
    for key in path[:-1]:
        node[key] = dict(node[key])
        node = node[key]
    del node[path[-1]]
    return out


def replaced(state: dict[str, Any], value: Any, *path: str) -> dict[str, Any]:
    out = without(state, *path)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


@pytest.mark.parametrize(("change", "named"), [
    (lambda s: without(s, "archive"), "'archive'"),
    (lambda s: without(s, "emitter"), "'emitter'"),
    (lambda s: without(s, "entered"), "'entered'"),
    (lambda s: without(s, "initial_genomes"), "'initial_genomes'"),
    (lambda s: replaced(s, np.zeros(2), "left"), "'left'"),
    (lambda s: replaced(s, [1, 2], "entered"), "'entered'"),
    (lambda s: replaced(s, {"nothing": 1}, "initial_genomes"), "'initial_genomes'"),
    (lambda s: without(s, "archive", "stats"), "'archive'.*'stats'"),
    (lambda s: without(s, "archive", "fields", "solution"), "'archive'.*'fields'"),
    (lambda s: without(s, "emitter", "rng"), "'emitter'.*'rng'"),
    (lambda s: without(s, "emitter", "last_inserted"), "'emitter'.*'last_inserted'"),
    (lambda s: replaced(s, np.zeros(3), "emitter", "curiosity"), "'emitter'.*'curiosity'"),
    (lambda s: replaced(s, "yes", "emitter", "initialised"), "'emitter'.*'initialised'"),
    (lambda s: replaced(s, np.zeros(3), "emitter", "last_inserted"),
     "'emitter'.*'last_inserted'"),
    (lambda s: replaced(s, {"array": 3}, "emitter", "initial_genomes"),
     "'emitter'.*'initial_genomes'"),
    (lambda s: replaced(s, {"bit_generator": "MT19937", "state": {}}, "emitter", "rng"),
     "MT19937"),
    (lambda s: [], "must be a dict"),
])
def test_a_malformed_state_is_a_state_error_naming_the_entry(change: Any, named: str) -> None:
    task = sphere()
    original, _ = two_batches_in(task)
    fresh = MapElites(**PARAMS)
    fresh.setup(task, np.random.SeedSequence(3))
    with pytest.raises(StateError, match=named):
        fresh.load_state_dict(change(original.state_dict()))


def test_a_state_of_another_grid_is_a_state_error() -> None:
    task = sphere()
    original = MapElites(**PARAMS)
    original.setup(task, np.random.SeedSequence(3))
    Driver(original, task).step()
    other = qdmod.tasks.make("sphere", dim=6)
    fresh = MapElites(**PARAMS)
    fresh.setup(other, np.random.SeedSequence(3))
    with pytest.raises(StateError, match=r"'archive'.*field 'solution'"):
        fresh.load_state_dict(original.state_dict())


# -- through the Optimizer's checkpoints --------------------------------------------------


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_a_resumed_run_matches_an_uninterrupted_one(kind: str, tmp_path: Path) -> None:
    arguments: dict[str, Any] = dict(strategy="map-elites", seed=3,
                                     strategy_params=dict(batch_size=10, init_size=10))
    run_dir = tmp_path / "run"
    first = qdmod.Optimizer(task=TASKS[kind](), **arguments, run_dir=run_dir,
                            checkpoint_every=2)
    first.run(60)
    first.close()
    resumed = qdmod.Optimizer.resume(run_dir)
    try:
        result = resumed.run(100)
        population = resumed.population()
    finally:
        resumed.close()
    whole = qdmod.Optimizer(task=TASKS[kind](), **arguments)
    try:
        expected = whole.run(100)
        expected_population = whole.population()
    finally:
        whole.close()
    assert len(result.metrics) == len(expected.metrics) == 10
    columns = [c for c in expected.metrics.columns if c != "elapsed_s"]
    assert result.metrics[columns].equals(expected.metrics[columns])
    if kind == "robot":  # genomes are objects: compare them by their JSON
        rep = whole.task.representation
        for frame in (population, expected_population):
            frame["genome"] = [rep.serialize(g) for g in frame["genome"]]
    assert population.equals(expected_population)
    assert len(population) > 5


@pytest.mark.parametrize("change", ["clear", "add"])
def test_elites_changed_between_tells_are_read_from_the_archive_again(change: str) -> None:
    # tell() reuses the elite ids it read after the last add while the archive is as it
    # left it; a change made outside it must be seen (pyribs makes new stats for it)
    opt = qdmod.Optimizer("map-elites", sphere(), seed=3, lineage=False,
                          strategy_params=PARAMS)
    for _ in range(3):
        opt.step()
    archive = opt.strategy.archive
    elites = archive.data()
    if change == "clear":
        archive.clear()
    else:  # one elite replaced by a better solution in its cell, with a foreign id
        archive.add(elites["solution"][:1], elites["objective"][:1] + 1e6,
                    elites["measures"][:1], id=np.array([10**9]), parents=np.full((1, 2), -1),
                    birth=np.array([0]))
    opt.step()
    entered, left = opt.strategy.membership_changes()
    ids = archive.data("id")
    if change == "clear":
        assert len(left) == 0 and set(entered.tolist()) == set(ids.tolist())
    else:
        assert 10**9 not in entered.tolist()  # it entered outside a tell
        assert set(left.tolist()) <= set(elites["id"].tolist()) | {10**9}
    assert set(entered.tolist()) <= set(ids.tolist())
