"""A pyribs GridArchive saved as data (archive_state) and restored into a new one."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import ribs
from ribs.archives import ArchiveStats, GridArchive

import qdmod
from qdmod.descriptor_space import ARCHIVE_FIELDS, DescriptorSpace
from qdmod.state_encoding import StateError, read_state_file, write_state_file
from qdmod.strategies import archive_state as module
from qdmod.strategies.archive_state import archive_state, load_archive_state
from qdmod.task import Task

OPERATORS = np.array(["init", "mutation", "crossover"], dtype=object)


def sphere() -> Task:
    return qdmod.tasks.make("sphere", dim=4)


def robot() -> Task:
    return qdmod.tasks.make("surrogate-locomotion")


TASKS = {"sphere": sphere, "robot": robot}


def new_archive(task: Task, seed: int, space: DescriptorSpace | None = None) -> GridArchive:
    rep = task.representation
    return (space or task.descriptor_space).make_archive(rep.solution_dim, rep.solution_dtype,
                                                         seed=seed)


def archive_with_operators(task: Task, seed: int) -> GridArchive:
    """An archive as qdmod built them until 2026-12-24: an object ``operator`` field too."""
    rep, space = task.representation, task.descriptor_space
    return GridArchive(solution_dim=rep.solution_dim, solution_dtype=rep.solution_dtype,
                       dims=space.resolution,
                       ranges=list(zip(space.lower, space.upper, strict=True)),
                       qd_score_offset=space.qd_offset, seed=seed,
                       extra_fields={**ARCHIVE_FIELDS, "operator": ((), object)})


def batch(task: Task, rng: np.random.Generator, n: int, first_id: int,
          operators: bool = False) -> dict[str, Any]:
    """A batch to add: random genomes (some of them mutated) and their evaluation."""
    rep = task.representation
    genomes = rep.random(n, rng)
    genomes = rep.mutate(genomes, rng) if first_id else genomes
    evaluated = task.evaluate(genomes)
    return {
        "solution": genomes,
        "objective": np.asarray(evaluated.fitness, dtype=np.float64),
        "measures": np.asarray(evaluated.descriptors, dtype=np.float64),
        "id": np.arange(first_id, first_id + n, dtype=np.int64),
        "parents": rng.integers(-1, max(first_id, 1), size=(n, 2)).astype(np.int64),
        "birth": np.full(n, first_id, dtype=np.int64),
        **({"operator": OPERATORS[rng.integers(0, 3, size=n)]} if operators else {}),
    }


def filled(task: Task, batches: int = 4, n: int = 30, seed: int = 0,
           operators: bool = False) -> GridArchive:
    archive = archive_with_operators(task, seed) if operators else new_archive(task, seed=seed)
    rng = np.random.default_rng(seed)
    for k in range(batches):
        archive.add(**batch(task, rng, n, first_id=k * n, operators=operators))
    archive.sample_elites(5)  # advances the archive's own generator
    return archive


def genome_texts(task: Task, genomes: np.ndarray) -> list[Any]:
    rep = task.representation
    return [None if g is None else rep.serialize(g) for g in genomes]


def same_value(task: Task, name: str, a: Any, b: Any) -> bool:
    """Exactly equal: arrays by dtype, shape and bits; object genomes by their JSON."""
    if isinstance(a, np.ndarray) and a.dtype == object and name == "solution":
        return (isinstance(b, np.ndarray) and a.shape == b.shape
                and genome_texts(task, a) == genome_texts(task, b))
    if name == "solution" and task.representation.solution_dtype is object:
        return genome_texts(task, np.array([a, None], dtype=object)) == genome_texts(
            task, np.array([b, None], dtype=object))
    if isinstance(a, np.ndarray | np.generic):
        if a.dtype == object:
            return type(a) is type(b) and a.shape == b.shape and a.tolist() == b.tolist()
        return (type(a) is type(b) and a.dtype == b.dtype and a.shape == b.shape
                and a.tobytes() == b.tobytes())
    return type(a) is type(b) and a == b


def assert_same_archive(task: Task, a: GridArchive, b: GridArchive) -> None:
    """Every store field and property, the generator, the best elite and the stats."""
    sa, sb = a._store, b._store
    assert list(sa._fields) == list(sb._fields)
    occupied = sa._props["occupied"]
    for name in sa._fields:
        x, y = sa._fields[name], sb._fields[name]
        if x.dtype == object and name == "solution":
            # only occupied cells hold genomes; the others are None as built
            assert genome_texts(task, x[occupied]) == genome_texts(task, y[occupied])
            assert all(g is None for g in y[~occupied])
        else:
            assert same_value(task, name, x, y), name
    assert list(sa._props) == list(sb._props)
    for name in sa._props:
        assert same_value(task, name, sa._props[name], sb._props[name]), name
    assert a._rng.bit_generator.state == b._rng.bit_generator.state
    assert same_value(task, "objective_sum", a._objective_sum, b._objective_sum)
    for f in dataclasses.fields(ArchiveStats):
        x, y = getattr(a.stats, f.name), getattr(b.stats, f.name)
        assert same_value(task, f.name, x, y), f.name
    if a.best_elite is None:
        assert b.best_elite is None
    else:
        assert list(a.best_elite) == list(b.best_elite)
        for name, value in a.best_elite.items():
            assert same_value(task, name, value, b.best_elite[name]), name


def through_file(tmp_path: Path, state: Any) -> Any:
    path = tmp_path / "archive.npz"
    write_state_file(path, state)
    return read_state_file(path)


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_round_trip_through_a_file_restores_every_field_and_continues_alike(
    kind: str, tmp_path: Path
) -> None:
    task = TASKS[kind]()
    original = filled(task)
    assert len(original) > 5
    restored = new_archive(task, seed=123)  # another seed: the generator must be restored
    load_archive_state(restored, through_file(tmp_path, archive_state(original,
                                                                      task.representation)),
                       task.representation)
    assert_same_archive(task, original, restored)

    rng = np.random.default_rng(7)
    for k in range(3):
        more = batch(task, rng, 40, first_id=1000 + 40 * k)
        first = original.add(**more)
        second = restored.add(**more)
        assert list(first) == list(second)
        for name in first:
            assert same_value(task, name, first[name], second[name]), name
        assert_same_archive(task, original, restored)
    x, y = original.sample_elites(20), restored.sample_elites(20)
    for name in x:
        assert same_value(task, name, x[name], y[name]), name
    assert original.stats.qd_score == restored.stats.qd_score  # bit-identical sums


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_an_empty_archive_round_trips(kind: str, tmp_path: Path) -> None:
    task = TASKS[kind]()
    original = new_archive(task, seed=5)
    restored = new_archive(task, seed=6)
    load_archive_state(restored, through_file(tmp_path, archive_state(original,
                                                                      task.representation)),
                       task.representation)
    assert_same_archive(task, original, restored)
    assert restored.empty and restored.best_elite is None and restored.stats.obj_max is None


def test_the_state_is_a_snapshot_and_shares_nothing() -> None:
    task = sphere()
    archive = filled(task)
    state = archive_state(archive, task.representation)
    objective = state["fields"]["objective"].copy()
    archive.add(**batch(task, np.random.default_rng(9), 50, first_id=500))
    assert state["fields"]["objective"].tobytes() == objective.tobytes()

    restored = new_archive(task, seed=1)
    load_archive_state(restored, state, task.representation)
    restored.add(**batch(task, np.random.default_rng(10), 50, first_id=900))
    assert state["fields"]["objective"].tobytes() == objective.tobytes()


def test_object_genomes_are_stored_as_json_of_the_occupied_cells_only() -> None:
    task = robot()
    archive = filled(task)
    state = archive_state(archive, task.representation)
    solution = state["fields"]["solution"]
    cells = np.flatnonzero(archive._store._props["occupied"])
    np.testing.assert_array_equal(solution["cells"], cells)
    assert solution["genomes"]["json"] == genome_texts(task, archive._store._fields["solution"]
                                                       [cells])


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_another_object_field_is_stored_as_it_is_and_round_trips(kind: str,
                                                                   tmp_path: Path) -> None:
    task = TASKS[kind]()
    original = filled(task, operators=True)
    state = archive_state(original, task.representation)
    assert state["fields"]["operator"].dtype == object  # plain strings, stored directly
    restored = archive_with_operators(task, seed=9)
    load_archive_state(restored, through_file(tmp_path, state), task.representation)
    assert_same_archive(task, original, restored)


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_a_state_saved_with_operators_loads_into_an_archive_without_them(
        kind: str, tmp_path: Path) -> None:
    """Checkpoints until 2026-12-24 stored each elite's operator; it is dropped on load."""
    task = TASKS[kind]()
    old = filled(task, operators=True)
    saved = through_file(tmp_path, archive_state(old, task.representation))
    restored = new_archive(task, seed=9)
    load_archive_state(restored, saved, task.representation)
    assert "operator" in saved["fields"] and "operator" in saved["layout"]["fields"]  # kept
    assert list(restored._store._fields) == [n for n in old._store._fields if n != "operator"]
    for name in restored._store._fields:
        x, y = old._store._fields[name], restored._store._fields[name]
        occupied = old._store._props["occupied"]
        assert same_value(task, name, x[occupied], y[occupied]), name
    assert old._rng.bit_generator.state == restored._rng.bit_generator.state
    assert old.stats == restored.stats
    rng = np.random.default_rng(3)
    more = batch(task, rng, 40, first_id=1000, operators=True)
    assert same_value(task, "status", old.add(**more)["status"],
                      restored.add(**{k: v for k, v in more.items() if k != "operator"})["status"])
    np.testing.assert_array_equal(old.sample_elites(9)["index"], restored.sample_elites(9)["index"])


def test_a_mismatched_archive_is_a_state_error_naming_the_difference(tmp_path: Path) -> None:
    task = sphere()
    state = through_file(tmp_path, archive_state(filled(task), task.representation))
    space = task.descriptor_space
    rep = task.representation

    other_dims = DescriptorSpace(space.names, space.lower, space.upper,
                                 tuple(r // 2 for r in space.resolution))
    with pytest.raises(StateError, match="field 'solution'"):
        load_archive_state(new_archive(task, 0, other_dims), state, rep)

    transposed = DescriptorSpace(space.names, space.lower, space.upper,
                                 (space.resolution[0] * 2, space.resolution[1] // 2))
    with pytest.raises(StateError, match="dims"):
        load_archive_state(new_archive(task, 0, transposed), state, rep)

    wider = DescriptorSpace(space.names, space.lower, tuple(u + 1 for u in space.upper),
                            space.resolution)
    with pytest.raises(StateError, match="upper_bounds"):
        load_archive_state(new_archive(task, 0, wider), state, rep)

    longer = qdmod.tasks.make("sphere", dim=5)
    with pytest.raises(StateError, match="field 'solution'"):
        load_archive_state(new_archive(longer, 0), state, longer.representation)

    with pytest.raises(StateError, match="field 'solution'"):
        load_archive_state(new_archive(robot(), 0), state, robot().representation)


def mutated(state: dict[str, Any], path: tuple[str, ...], value: Any) -> dict[str, Any]:
    """A deep-enough copy of ``state`` with ``path`` set to ``value`` (deleted if ...)."""
    out = dict(state)
    node = out
    for key in path[:-1]:
        node[key] = dict(node[key])
        node = node[key]
    if value is ...:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


@pytest.mark.parametrize(("path", "value", "named"), [
    (("rng",), ..., "'rng'"),
    (("stats",), ..., "'stats'"),
    (("fields", "objective"), ..., "'fields'"),
    (("fields", "objective"), np.zeros(3), "field 'objective'"),
    (("fields", "id"), "ids", "field 'id'"),
    (("props", "n_occupied"), 3, "n_occupied"),
    (("props", "n_occupied"), -1, "n_occupied"),
    (("props", "occupied"), np.zeros(5, dtype=bool), "props.occupied"),
    (("props", "updates"), [1], "props.updates"),
    (("props", "capacity"), 7, "capacity"),
    (("rng", "bit_generator"), "Nope", "bit generator"),
    (("objective_sum",), 1.5, "objective_sum"),
    (("stats", "num_elites"), 0, "num_elites"),
    (("stats", "qd_score"), "high", "stats.qd_score"),
    (("best_elite", "objective"), ..., "best_elite"),
    (("best_elite", "objective"), np.float32(1), "best_elite.objective"),
    (("layout", "epsilon"), 0.5, "epsilon"),
    (("layout", "fields"), {}, "fields"),
])
def test_a_malformed_state_is_a_state_error_naming_the_entry(
    path: tuple[str, ...], value: Any, named: str
) -> None:
    task = sphere()
    original = filled(task)
    state = archive_state(original, task.representation)
    target = new_archive(task, seed=0)
    before = archive_state(target, task.representation)
    with pytest.raises(StateError, match=named):
        load_archive_state(target, mutated(state, path, value), task.representation)
    # nothing was restored: the archive is still the empty one just built
    assert len(target) == 0
    assert target._rng.bit_generator.state == before["rng"]


def test_malformed_object_genomes_are_a_state_error() -> None:
    task = robot()
    state = archive_state(filled(task), task.representation)
    solution = state["fields"]["solution"]
    bad = dict(solution, genomes={"json": ["{not json"] * len(solution["cells"])})
    with pytest.raises(StateError, match="field 'solution'"):
        load_archive_state(new_archive(task, 0), mutated(state, ("fields", "solution"), bad),
                           task.representation)
    short = dict(solution, cells=solution["cells"][:-1])
    with pytest.raises(StateError, match="field 'solution'"):
        load_archive_state(new_archive(task, 0), mutated(state, ("fields", "solution"), short),
                           task.representation)
    with pytest.raises(StateError, match="must be a dict"):
        load_archive_state(new_archive(task, 0), [], task.representation)  # type: ignore[arg-type]


def test_the_pyribs_internals_it_reads_are_pinned() -> None:
    """archive_state reads pyribs internals; this fails first if a pyribs release moves them.

    Written against pyribs 0.12.2 (ribs/archives/_grid_archive.py, _array_store.py). If
    this fails, re-read those files: a new attribute that changes after construction
    must be saved by archive_state and restored by load_archive_state.
    """
    task = sphere()
    archive = filled(task)
    # touch every reader that might cache something on the archive or its store
    archive.retrieve(np.zeros((3, 2)))
    archive.data()
    archive.data(["index", "id"], return_type="tuple")
    _ = archive.stats, archive.best_elite, archive.field_list, archive.dtypes, archive.cells
    _ = archive._store.field_desc, archive._store.field_list
    assert set(vars(archive)) == {*module.ARCHIVE_ATTRIBUTES, *module.LAYOUT_ATTRIBUTES}
    assert set(vars(archive._store)) <= set(module.STORE_ATTRIBUTES)
    assert {"_xp", "_device", "_props", "_fields"} <= set(vars(archive._store))
    assert tuple(archive._store._props) == module.PROPS
    assert tuple(f.name for f in dataclasses.fields(ArchiveStats)) == module.STATS_FIELDS
    assert isinstance(archive._rng, np.random.Generator)
    assert list(archive._store._fields) == ["solution", "objective", "measures", "threshold",
                                            "id", "parents", "birth"]
    # pyproject pins ribs to 0.12.x; a new minor version needs these internals re-read
    assert ribs.__version__.startswith("0.12."), "re-check the internals above for this pyribs"


def test_an_archive_with_unknown_state_is_refused() -> None:
    task = sphere()
    archive = filled(task)
    archive._cache = {}  # what a future pyribs might add
    with pytest.raises(StateError, match="_cache"):
        archive_state(archive, task.representation)
    del archive._cache
    archive._store._extra = 1
    with pytest.raises(StateError, match=r"_store\._extra"):
        archive_state(archive, task.representation)
