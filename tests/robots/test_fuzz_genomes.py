"""Fuzzing the robot genome's JSON form and the evaluation of broken genomes.

Whatever text, JSON or in-memory tree comes in, the reader and writer either give a
valid result or raise exactly :class:`~qdmod.robots.encoding.MorphologyError` (the
library's own ``ValueError``) naming where the problem is; never a KeyError,
TypeError, AttributeError, RecursionError, IndexError or OverflowError from inside.
A broken genome given to a run is evaluated as failed, with its error, and the rest of
its batch (and of the run) is kept.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qdmod
from qdmod.evaluation import evaluate_safely
from qdmod.individuals import FAILED, OK, object_array
from qdmod.robots.controller import BOUNDS, PARAMETERS, WaveController
from qdmod.robots.encoding import (
    FORMAT,
    MAX_DOCUMENT_DEPTH,
    VERSION,
    MorphologyError,
    from_json,
    to_dict,
    to_json,
    validate,
)
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.operators import UNWRITABLE_FORMAT, MorphologyRepresentation

from morphology_strategies import morphologies

FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FEW = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

REPRESENTATION = MorphologyRepresentation()

# A message names where the problem is: a path of faces from the root, or the document.
NAMES_THE_PLACE = re.compile(r"^root\b|morpholog")

# --------------------------------------------------------------------------- values

#: Numbers a corrupted document may hold: NaN, infinities, huge and negative values,
#: values just outside every controller bound, ints too big for a float.
bad_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0]),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.sampled_from([10**400, -(10**400), 2**63, -(2**63) - 1, 2**1000]),
    st.sampled_from([v + d for lo, hi in BOUNDS.values() for v in (lo, hi)
                     for d in (-1e-9, 1e-9, -1.0, 1.0)]),
)

json_scalars = st.one_of(st.none(), st.booleans(), bad_numbers, st.text(max_size=8),
                         st.sampled_from(["rect", "servo", "Rect", "wheel", "", "front",
                                          "top", "back", FORMAT]))

json_values = st.recursive(
    json_scalars,
    lambda inner: st.lists(inner, max_size=3)
    | st.dictionaries(st.sampled_from(["format", "version", "root", "type", "rotation",
                                       "children", "controller", "front", "left", "right",
                                       "top", "back", *PARAMETERS]) | st.text(max_size=5),
                      inner, max_size=5),
    max_leaves=25,
)


def dumps(value: Any) -> str:
    """JSON text of any drawn value (NaN and Infinity as Python's json writes them)."""
    return json.dumps(value)


# --------------------------------------------------------------------------- the property


def read_or_clear_error(text: str | bytes, representation: MorphologyRepresentation =
                        REPRESENTATION) -> Morphology | MorphologyError:
    """Reads ``text`` with both readers; a Morphology or the one MorphologyError.

    An accepted document must be a fully usable genome: valid, written back to the
    same tree, hashable, mutable, and read the same way by the representation (which
    only adds the size and depth limits).
    """
    try:
        m = from_json(text)
    except MorphologyError as error:
        assert type(error) is MorphologyError
        message = str(error)
        assert message and NAMES_THE_PLACE.search(message), message
        with pytest.raises(MorphologyError):
            representation.deserialize(text)
        return error
    validate(m, max_modules=None, max_depth=None)
    assert from_json(to_json(m)) == m
    hash(m)
    try:
        limited = representation.deserialize(text)
    except MorphologyError as error:
        assert re.search(r"max_modules|max_depth", str(error)), str(error)
    else:
        assert limited == m
        child = representation.mutate_one(limited, np.random.default_rng(0))
        validate(child, max_modules=representation.max_modules,
                 max_depth=representation.max_depth)
    return m


@FUZZ
@given(st.one_of(st.text(), st.binary(max_size=64),
                 st.text(alphabet='{}[]":,0123456789.-eE tnrufalsNI', max_size=80)))
def test_arbitrary_text_and_bytes_give_a_morphology_or_a_morphology_error(
        text: str | bytes) -> None:
    assert isinstance(read_or_clear_error(text), MorphologyError)


@FUZZ
@given(json_values)
def test_valid_json_of_any_shape_gives_a_morphology_or_a_morphology_error(
        value: Any) -> None:
    for document in (value, {"format": FORMAT, "version": VERSION, "root": value}):
        read_or_clear_error(dumps(document))


def test_non_text_arguments_are_a_morphology_error() -> None:
    for value in (None, 3, 1.5, ["{}"], {"format": FORMAT}, object()):
        with pytest.raises(MorphologyError, match="must be text"):
            from_json(value)  # type: ignore[arg-type]
        with pytest.raises(MorphologyError, match="expected a Morphology"):
            validate(value)  # type: ignore[arg-type]
        with pytest.raises(MorphologyError, match="expected a Morphology"):
            to_json(value)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- mutated genomes


def nodes_with_paths(document: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """Every node of a document with its path of faces (``"root.front.left"``)."""
    out, stack = [], [("root", document["root"])]
    while stack:
        path, node = stack.pop()
        out.append((path, node))
        stack.extend((f"{path}.{face}", child) for face, child in node["children"].items())
    return out


@st.composite
def mutated_documents(draw: st.DrawFn) -> tuple[dict[str, Any], str, str | None]:
    """A valid genome's document with one thing broken: (document, path, field).

    ``path`` is where the break is ("document" for the document's own keys) and
    ``field`` the key or controller parameter concerned (None when it is a face).
    """
    document = to_dict(draw(morphologies(max_modules=8)))
    nodes = nodes_with_paths(document)
    servos = [(p, n) for p, n in nodes if n["type"] == "servo"]
    operations = ["document", "drop", "retype", "unknown_key", "kind", "rotation", "face"]
    if servos:
        operations += ["controller"] * 3 + ["controller_drop"]
    operation = draw(st.sampled_from(operations))
    if operation == "document":
        key = draw(st.sampled_from(["format", "version", "root"]))
        if draw(st.booleans()):
            del document[key]
        else:
            document[key] = draw(json_values)
        return document, "document", key
    if operation == "unknown_key":
        path, node = draw(st.sampled_from(nodes))
        key = draw(st.text(min_size=1, max_size=6).filter(
            lambda k: k not in ("type", "rotation", "children", "controller")))
        node[key] = draw(json_values)
        return document, path, key
    if operation in ("controller", "controller_drop"):
        path, node = draw(st.sampled_from(servos))
        name = draw(st.sampled_from(PARAMETERS))
        if operation == "controller_drop":
            del node["controller"][name]
        else:
            node["controller"][name] = draw(bad_numbers | json_scalars)
        return document, path, name
    path, node = draw(st.sampled_from(nodes))
    if operation == "drop":
        key = draw(st.sampled_from(sorted(node)))
        del node[key]
        return document, path, key
    if operation == "retype":
        key = draw(st.sampled_from(sorted(node)))
        node[key] = draw(json_values)
        return document, path, key
    if operation == "kind":
        node["type"] = draw(st.sampled_from(["rect", "servo", "wheel", "", "RECT"])
                            | st.text(max_size=6))
        return document, path, "type"
    if operation == "rotation":
        node["rotation"] = draw(st.sampled_from([-1, 4, 2**64, 1.0, 0.5, True, None, "1"])
                                | bad_numbers)
        return document, path, "rotation"
    face = draw(st.sampled_from(["bottom", "back", "top", "front", "", "0"])
                | st.text(max_size=5))
    node["children"][face] = draw(st.sampled_from([
        {"type": "rect", "rotation": 0, "children": {}}, None, [], "rect", 0,
    ]))
    return document, path, None


@FUZZ
@given(mutated_documents())
def test_a_broken_genome_document_is_an_error_that_names_where(
        case: tuple[dict[str, Any], str, str | None]) -> None:
    document, path, field = case
    result = read_or_clear_error(dumps(document))
    if isinstance(result, Morphology):
        return  # the change left a valid genome (e.g. another in-range value)
    message = str(result)
    if path == "document":
        assert "morphology" in message or message.startswith("root"), message
        return
    assert path in message, (path, message)
    if field is not None and field not in ("children",):
        # The field is named, or the node's whole shape is (a missing/broken key
        # can also surface as the node's type or controller being wrong).
        assert field in message or re.search(r"controller|type|children|must be|"
                                             r"unknown key|missing key", message), message


@FUZZ
@given(st.sampled_from(PARAMETERS), bad_numbers | st.floats(-10, 10))
def test_out_of_range_controller_parameters_are_rejected_naming_the_parameter(
        name: str, value: float | int) -> None:
    controller = {"amplitude": 0.5, "frequency": 1.0, "phase": 0.0, "offset": 0.0,
                  name: value}
    document = {"format": FORMAT, "version": VERSION, "root": {
        "type": "rect", "rotation": 0, "children": {"left": {
            "type": "servo", "rotation": 1, "controller": controller, "children": {}}}}}
    result = read_or_clear_error(dumps(document))
    lo, hi = BOUNDS[name]
    in_bounds = lo <= value <= hi  # False for NaN
    if in_bounds:
        servo = result.root.children["left"]
        assert getattr(servo.controller, name) == float(value)
    else:
        assert isinstance(result, MorphologyError)
        assert str(result).startswith("root.left: controller " + name), str(result)
    with pytest.raises(ValueError, match=name) if not in_bounds else _nothing():
        WaveController(**{name: value})


class _nothing:
    """A context manager that expects nothing (the in-bounds branch above)."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        return False


@FEW
@given(st.integers(0, 3 * MAX_DOCUMENT_DEPTH), st.sampled_from(["rect", "servo"]))
def test_deep_documents_are_read_up_to_the_document_limit_and_rejected_beyond(
        depth: int, kind: str) -> None:
    controller = '"controller":{"amplitude":0.1,"frequency":1,"phase":0,"offset":0},'
    link = ('{"type":"' + kind + '","rotation":0,' + (controller if kind == "servo" else "")
            + '"children":{"front":')
    text = ('{"format":"qdmod.morphology","version":1,"root":{"type":"rect","rotation":0,'
            '"children":{"front":' + link * depth + '{"type":"rect","rotation":0,'
            '"children":{}}' + "}}" * depth + "}}}")
    result = read_or_clear_error(text)
    if depth + 1 <= MAX_DOCUMENT_DEPTH:
        assert isinstance(result, Morphology) and result.depth() == depth + 1
        with pytest.raises(MorphologyError, match="max_depth=4") if depth + 1 > 4 \
                else _nothing():
            REPRESENTATION.deserialize(text)
    else:
        assert isinstance(result, MorphologyError)
        assert re.search(r"nested|recursion", str(result)), str(result)


def test_a_document_nested_far_beyond_any_limit_is_an_error_not_a_crash() -> None:
    text = '{"format":"qdmod.morphology","version":1,"root":' + "[" * 200_000 + "]" * 200_000
    with pytest.raises(MorphologyError, match="malformed morphology JSON"):
        from_json(text + "}")


# --------------------------------------------------------------------------- trees in memory

anything = st.one_of(json_scalars, st.just(object()), st.lists(st.integers(), max_size=2),
                     st.just(np.float32(0.5)), st.just(np.int64(2)), st.just(np.nan))


@st.composite
def broken_trees(draw: st.DrawFn) -> Morphology:
    """A valid tree with one module's field set to anything, or a shared or cyclic link."""
    m = draw(morphologies(max_modules=6))
    modules = m.modules()
    target = draw(st.sampled_from(modules))
    how = draw(st.sampled_from(["kind", "rotation", "controller", "controller_value",
                                "children", "child", "face", "cycle", "shared"]))
    if how == "kind":
        target.kind = draw(anything)
    elif how == "rotation":
        target.rotation = draw(anything | bad_numbers)
    elif how == "controller":
        target.controller = draw(anything)
    elif how == "controller_value":
        controller = WaveController()
        object.__setattr__(controller, draw(st.sampled_from(PARAMETERS)),
                           draw(anything | bad_numbers))
        target.controller = controller
    elif how == "children":
        target.children = draw(anything)
    elif how == "child":
        target.children[draw(st.sampled_from(["front", "left", "top"]))] = draw(anything)
    elif how == "face":
        target.children[draw(anything.filter(lambda v: _hashable(v)))] = Module("rect")
    else:
        other = draw(st.sampled_from(modules))
        linked = target if how == "cycle" else other
        host = draw(st.sampled_from(modules))
        host.children["front" if "front" not in host.children else "left"] = linked
    return m


def _hashable(value: Any) -> bool:
    try:
        hash(value)
    except TypeError:
        return False
    return True


@FUZZ
@given(broken_trees())
def test_broken_trees_in_memory_are_validated_written_and_serialised_without_crashing(
        m: Morphology) -> None:
    try:
        validate(m, max_modules=None, max_depth=None)
        valid = True
    except MorphologyError as error:
        assert type(error) is MorphologyError and str(error).startswith("root"), str(error)
        valid = False
    try:
        text = to_json(m)
    except MorphologyError as error:
        assert type(error) is MorphologyError and str(error).startswith("root"), str(error)
        assert not valid
        text = None
    if text is not None:
        read_or_clear_error(text)
    # The lineage store's form never raises; it reads back only what has a valid JSON
    # form (a shared subtree is written out twice, so that is a valid genome again).
    stored = REPRESENTATION.serialize(m)
    assert isinstance(stored, str)
    if text is None:
        assert json.loads(stored)["format"] == UNWRITABLE_FORMAT
    try:
        back = REPRESENTATION.deserialize(stored)
    except MorphologyError as error:
        assert type(error) is MorphologyError
    else:
        assert text is not None and back == from_json(text)
    # Variation never stops on a broken parent: it gets a valid child.
    rng = np.random.default_rng(1)
    for child in (REPRESENTATION.mutate_one(m, rng),
                  REPRESENTATION.crossover_one(m, m, rng),
                  REPRESENTATION.crossover_one(Morphology(), m, rng)):
        validate(child, max_modules=REPRESENTATION.max_modules,
                 max_depth=REPRESENTATION.max_depth)


def test_a_cycle_is_an_error_naming_where_it_closes() -> None:
    loop = Module("rect")
    loop.children["front"] = Module("servo", 0, WaveController(), {"left": loop})
    m = Morphology(Module("rect", 0, None, {"top": loop}))
    with pytest.raises(MorphologyError, match=r"^root\.top\.front\.left: the tree is cyclic"):
        to_json(m)
    with pytest.raises(MorphologyError, match="more than once"):
        validate(m, max_depth=None)
    stored = json.loads(REPRESENTATION.serialize(m))
    assert stored["format"] == UNWRITABLE_FORMAT and "cyclic" in stored["error"]
    with pytest.raises(MorphologyError, match="not a morphology document"):
        REPRESENTATION.deserialize(json.dumps(stored))


# --------------------------------------------------------------------------- evaluation

TASK = qdmod.robots.Locomotion(sim_seconds=0.2, warmup_seconds=0.0)


def walker() -> Morphology:
    """A root and one servo: valid, cheap to simulate."""
    return Morphology(Module("rect", 0, None, {
        "front": Module("servo", 0, WaveController(0.8, 1.5, 0.0, 0.0))}))


def with_nan_amplitude() -> Morphology:
    m = walker()
    controller = WaveController(0.8, 1.5, 0.0, 0.0)
    object.__setattr__(controller, "amplitude", math.nan)
    m.root.children["front"].controller = controller
    return m


def chain(length: int) -> Morphology:
    m = Morphology()
    node = m.root
    for _ in range(length):
        node.children["front"] = Module("rect")
        node = node.children["front"]
    return m


def cyclic() -> Morphology:
    loop = Module("rect")
    loop.children["front"] = loop
    return Morphology(Module("rect", 0, None, {"front": loop}))


#: Broken genomes and what their error must say.
BROKEN: dict[str, tuple[Any, str]] = {
    "nan": (with_nan_amplitude(), r"root\.front: controller amplitude is NaN"),
    "kind": (Morphology(Module("rect", 0, None, {"front": Module("wheel")})),
             r"root\.front: unknown module type 'wheel'"),
    "face": (Morphology(Module("rect", 0, None, {"bottom": Module("rect")})),
             r"root\.bottom: face 'bottom' is not offered"),
    "rotation": (Morphology(Module("rect", 7)), r"root: rotation must be an int in 0\.\.3"),
    "no controller": (Morphology(Module("rect", 0, None, {"front": Module("servo")})),
                      r"root\.front: servo module without a controller"),
    "too deep": (chain(6), r"depth 5 exceeds max_depth=4"),
    "cyclic": (cyclic(), r"more than once"),
    "text": ('{"format": "qdmod.morphology"}', r"genome is a str, not a Morphology"),
    "none": (None, r"genome is a NoneType"),
}


def test_evaluate_safely_marks_each_broken_genome_failed_and_keeps_the_rest() -> None:
    names = ["good", *BROKEN, "good again"]
    genomes = [walker(), *(g for g, _ in BROKEN.values()), walker()]
    result = evaluate_safely(TASK, object_array(genomes))
    assert result.status[0] == result.status[-1] == OK
    assert np.isfinite(result.fitness[[0, -1]]).all()
    assert result.fitness[0] == result.fitness[-1]  # the same robot, the same walk
    for row, name in enumerate(names[1:-1], start=1):
        assert result.status[row] == FAILED, name
        assert np.isnan(result.fitness[row]) and np.isnan(result.descriptors[row]).all()
        assert re.search(BROKEN[name][1], result.errors[row]), (name, result.errors[row])


@pytest.mark.parametrize("strategy, params", [
    ("map-elites", {"init_size": 12, "batch_size": 6}),
    ("nsga2", {"init_size": 12, "batch_size": 6}),
    ("ga", {"init_size": 12, "batch_size": 6, "elitism": 6}),
])
def test_a_run_seeded_with_broken_genomes_records_them_failed_and_goes_on(
        strategy: str, params: dict[str, int], tmp_path) -> None:
    seeds = [walker(), *(g for g, _ in BROKEN.values()), walker(), walker()]
    assert len(seeds) == params["init_size"]
    task = qdmod.robots.Locomotion(sim_seconds=0.2, warmup_seconds=0.0)
    with qdmod.Optimizer(strategy, task, seed=4, run_dir=tmp_path, strategy_params=params,
                         initial_genomes=seeds, checkpoint_every=1) as opt:
        result = opt.run(12 + 6 * 3)
    assert result.metrics["batch_failed"].iloc[0] == len(BROKEN)
    assert result.metrics["evaluations"].iloc[-1] == 30
    individuals = result.lineage.individuals(genomes=True)
    assert len(individuals) == 30 and individuals["id"].tolist() == list(range(30))
    first = individuals.iloc[:12]
    for row, (name, (_, pattern)) in enumerate(BROKEN.items(), start=1):
        assert first["status"].iloc[row] == FAILED, name
        assert re.search(pattern, first["error"].iloc[row]), (name, first["error"].iloc[row])
        with pytest.raises(MorphologyError):  # what was stored reads back as an error
            task.representation.deserialize(first["genome"].iloc[row])
    good = first["status"] == OK
    assert good.sum() == 3
    for text in first["genome"][good]:
        assert task.representation.deserialize(text) == walker()
    # Every later child is a valid genome, whoever its parents were.
    later = individuals.iloc[12:]
    for text in later["genome"]:
        validate(task.representation.deserialize(text))
    assert not later["error"].fillna("").str.contains("invalid genome").any()
    # The run can also be saved, broken genomes included.
    out = result.save(tmp_path / "saved")
    assert (out / "config.json").exists()


@FEW
@given(st.lists(st.sampled_from(sorted(BROKEN)), min_size=1, max_size=4),
       st.integers(0, 3))
def test_any_mix_of_broken_and_good_genomes_keeps_every_good_result(
        broken: list[str], good: int) -> None:
    genomes = [BROKEN[name][0] for name in broken] + [walker()] * good
    order = np.random.default_rng(len(broken) + 7 * good).permutation(len(genomes))
    batch = object_array([genomes[i] for i in order])
    result = evaluate_safely(TASK, batch)
    expected_ok = np.array([i >= len(broken) for i in order])
    np.testing.assert_array_equal(result.status == OK, expected_ok)
    assert np.isfinite(result.fitness[expected_ok]).all()
    assert all(isinstance(e, str) and e for e in result.errors[~expected_ok])
