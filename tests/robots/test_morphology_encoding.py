"""The morphology's JSON form, canonical hash and validation."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qdmod.robots.controller import BOUNDS, PARAMETERS, WaveController
from qdmod.robots.encoding import (
    FORMAT,
    VERSION,
    MorphologyError,
    canonical_hash,
    canonical_json,
    from_dict,
    from_json,
    to_dict,
    to_json,
    validate,
)
from qdmod.robots.morphology import Module, Morphology

from morphology_strategies import morphologies

SETTINGS = settings(max_examples=80, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

# --------------------------------------------------------------------------- strategies



def reordered(module: Module, rng: np.random.Generator) -> Module:
    """The same subtree with every children dict in a shuffled insertion order."""
    faces = list(module.children)
    rng.shuffle(faces)
    children = {f: reordered(module.children[f], rng) for f in faces}
    return Module(module.kind, module.rotation, module.controller, children)


def servo(children: dict[str, Module] | None = None, **params: float) -> Module:
    return Module("servo", 0, WaveController(**params), children or {})


def rect(children: dict[str, Module] | None = None, rotation: int = 0) -> Module:
    return Module("rect", rotation, None, children or {})


def sample() -> Morphology:
    """A small fixed tree: root -> front servo -> left rect, root -> top rect."""
    return Morphology(rect({
        "top": rect(rotation=2),
        "front": servo({"left": rect()}, amplitude=0.5, frequency=1.25, phase=-0.1,
                       offset=0.0),
    }))


# --------------------------------------------------------------------------- format


def test_document_layout_is_stable() -> None:
    expected = (
        '{"format": "qdmod.morphology", "version": 1, "root": {"type": "rect", '
        '"rotation": 0, "children": {"front": {"type": "servo", "rotation": 0, '
        '"controller": {"amplitude": 0.5, "frequency": 1.25, "phase": -0.1, "offset": 0.0}, '
        '"children": {"left": {"type": "rect", "rotation": 0, "children": {}}}}, '
        '"top": {"type": "rect", "rotation": 2, "children": {}}}}}'
    )
    assert to_json(sample()) == expected
    assert to_dict(sample())["format"] == FORMAT == "qdmod.morphology"
    assert to_dict(sample())["version"] == VERSION == 1


def test_canonical_json_is_sorted_and_compact() -> None:
    text = canonical_json(sample())
    assert " " not in text and "\n" not in text
    assert text == json.dumps(json.loads(text), sort_keys=True, separators=(",", ":"))
    assert text.index('"front"') < text.index('"top"')
    # Pinned: changing it breaks every stored hash, so it needs a new version.
    assert canonical_hash(sample()) == (
        "6e6b4b5c5ea36cebf301f60afdb045a9db254eb8d08e3e6319b329f4a2f4e5f5"
    )


def test_pretty_printing_reads_back() -> None:
    text = to_json(sample(), indent=2)
    assert "\n" in text
    assert from_json(text) == sample()


# --------------------------------------------------------------------------- round trips


@SETTINGS
@given(morphologies())
def test_round_trip_of_trees_is_exact(m: Morphology) -> None:
    back = from_json(to_json(m))
    assert back == m
    assert back is not m
    originals = [s.controller.as_array() for s in m.servos()]
    copies = [s.controller.as_array() for s in back.servos()]
    assert [a.tobytes() for a in originals] == [b.tobytes() for b in copies]
    assert [x.rotation for x in m.modules()] == [x.rotation for x in back.modules()]
    assert from_dict(to_dict(m)) == m
    validate(back)


@SETTINGS
@given(morphologies())
def test_round_trip_of_text_is_identity(m: Morphology) -> None:
    text = to_json(m)
    assert to_json(from_json(text)) == text
    assert canonical_json(from_json(canonical_json(m))) == canonical_json(m)


def test_signed_zero_and_tiny_floats_survive() -> None:
    m = Morphology(rect({"front": servo(amplitude=-0.0, frequency=0.2, phase=5e-324,
                                        offset=np.nextafter(1.57, 0.0))}))
    back = from_json(to_json(m))
    c = back.servos()[0].controller
    assert math.copysign(1.0, c.amplitude) == -1.0
    assert c.phase == 5e-324
    assert c.offset == np.nextafter(1.57, 0.0)


def test_integers_are_read_as_floats() -> None:
    d = to_dict(sample())
    d["root"]["children"]["front"]["controller"]["frequency"] = 1
    c = from_dict(d).servos()[0].controller
    assert c.frequency == 1.0 and isinstance(c.frequency, float)


# --------------------------------------------------------------------------- canonical hash


@SETTINGS
@given(morphologies(), st.integers(0, 2**32 - 1))
def test_canonical_form_ignores_insertion_order(m: Morphology, seed: int) -> None:
    other = Morphology(reordered(m.root, np.random.default_rng(seed)))
    assert canonical_json(other) == canonical_json(m)
    assert canonical_hash(other) == canonical_hash(m)
    assert other == m and hash(other) == hash(m)
    assert len({m, other}) == 1


def test_insertion_order_by_hand() -> None:
    a = Morphology(rect({"left": rect(), "front": servo(), "top": rect(rotation=1)}))
    b = Morphology(rect({"top": rect(rotation=1), "left": rect(), "front": servo()}))
    assert list(a.root.children) != list(b.root.children)
    assert canonical_hash(a) == canonical_hash(b)


@SETTINGS
@given(morphologies(), st.data())
def test_one_controller_value_changes_the_hash(m: Morphology, data: st.DataObject) -> None:
    servos = m.servos()
    if not servos:
        return
    target = data.draw(st.sampled_from(servos))
    name = data.draw(st.sampled_from(PARAMETERS))
    value = getattr(target.controller, name)
    lo, hi = BOUNDS[name]
    nudged = np.nextafter(value, hi if value < hi else lo)
    changed = m.copy()
    index = servos.index(target)
    s = changed.servos()[index]
    s.controller = WaveController(**{**{p: getattr(s.controller, p) for p in PARAMETERS},
                                     name: float(nudged)})
    assert canonical_hash(changed) != canonical_hash(m)
    assert changed != m


@SETTINGS
@given(morphologies(), st.data())
def test_one_rotation_changes_the_hash(m: Morphology, data: st.DataObject) -> None:
    changed = m.copy()
    modules = changed.modules()
    module = modules[data.draw(st.integers(0, len(modules) - 1))]
    module.rotation = (module.rotation + data.draw(st.integers(1, 3))) % 4
    assert canonical_hash(changed) != canonical_hash(m)
    assert changed != m


def test_body_differences_change_the_hash() -> None:
    base = sample()
    moved = sample()
    moved.root.children["left"] = moved.root.children.pop("top")
    kind = sample()
    kind.root.children["top"] = servo()
    extra = sample()
    extra.root.children["right"] = rect()
    hashes = {canonical_hash(m) for m in (base, moved, kind, extra)}
    assert len(hashes) == 4


# --------------------------------------------------------------------------- validation


def bad_controller(name: str, value: float) -> WaveController:
    """A controller holding a value its constructor would refuse."""
    c = WaveController()
    object.__setattr__(c, name, value)
    return c


@pytest.mark.parametrize(
    ("tree", "words"),
    [
        (Morphology(Module("servo", 0, WaveController())), ["root", "root must be a 'rect'"]),
        (Morphology(rect({"front": Module("wheel")})), ["root.front", "unknown module type",
                                                        "'wheel'"]),
        (Morphology(rect({"front": rect({"back": rect()})})),
         ["root.front.back", "face 'back'", "non-root rect"]),
        (Morphology(rect({"front": servo({"top": rect()})})),
         ["root.front.top", "face 'top'", "servo"]),
        (Morphology(rect({"bottom": rect()})), ["root.bottom", "face 'bottom'", "root rect"]),
        (Morphology(rect({"left": rect(rotation=4)})), ["root.left", "rotation", "0..3", "4"]),
        (Morphology(rect({"left": rect(rotation=-1)})), ["root.left", "rotation"]),
        (Morphology(rect({"left": Module("rect", 1.0)})), ["root.left", "rotation", "1.0"]),
        (Morphology(rect({"left": Module("rect", True)})), ["root.left", "rotation", "True"]),
        (Morphology(rect({"left": Module("servo")})),
         ["root.left", "servo module without a controller"]),
        (Morphology(rect({"left": Module("rect", 0, WaveController())})),
         ["root.left", "rect module must not have a controller"]),
        (Morphology(Module("rect", 0, WaveController())), ["root", "must not have a controller"]),
        (Morphology(rect({"top": Module("servo", 0, bad_controller("phase", math.nan))})),
         ["root.top", "phase", "NaN"]),
        (Morphology(rect({"top": Module("servo", 0, bad_controller("frequency", 2.5))})),
         ["root.top", "frequency", "2.5", "out of bounds"]),
        (Morphology(rect({"top": Module("servo", 0, bad_controller("offset", -math.inf))})),
         ["root.top", "offset", "out of bounds"]),
        (Morphology(rect({"top": Module("servo", 0, bad_controller("amplitude", "1"))})),
         ["root.top", "amplitude", "must be a number"]),
        (Morphology(rect({"top": Module("servo", 0, {"amplitude": 0.0})})),
         ["root.top", "WaveController"]),
        (Morphology(rect({"top": "rect"})), ["root.top", "must be a Module"]),
        (Morphology(rect({3: rect()})), ["root", "face names must be strings"]),
    ],
)
def test_validation_names_the_problem_and_where(tree: Morphology, words: list[str]) -> None:
    with pytest.raises(MorphologyError) as info:
        validate(tree)
    for word in words:
        assert word in str(info.value)
    assert isinstance(info.value, ValueError)


def chain(length: int) -> Morphology:
    """Root plus ``length`` Rects one in front of the other (depth ``length``)."""
    node = rect()
    for _ in range(length - 1):
        node = rect({"front": node})
    return Morphology(rect({"front": node}) if length else rect())


def test_depth_limit() -> None:
    validate(chain(4), max_depth=4)
    with pytest.raises(MorphologyError, match=r"root\.front\.front\.front\.front\.front: "
                                              r"depth 5 exceeds max_depth=4"):
        validate(chain(5))
    validate(chain(5), max_depth=None)
    validate(chain(5), max_depth=5)


def test_size_limit() -> None:
    full = Morphology(rect({f: rect({g: rect() for g in ("front", "left", "right")})
                            for f in ("front", "left", "right", "top")}))
    assert full.size() == 17
    validate(full, max_modules=17)
    with pytest.raises(MorphologyError, match="17 modules, more than max_modules=16"):
        validate(full, max_modules=16)
    validate(full, max_modules=None)


def test_shared_and_cyclic_subtrees_are_rejected() -> None:
    shared = rect()
    with pytest.raises(MorphologyError, match=r"root\.left: module appears more than once"):
        validate(Morphology(rect({"front": shared, "left": shared})))
    loop = rect()
    loop.children["front"] = loop
    with pytest.raises(MorphologyError, match="more than once"):
        validate(Morphology(rect({"front": loop})), max_depth=None)


def test_validate_rejects_non_morphologies() -> None:
    with pytest.raises(MorphologyError, match="expected a Morphology"):
        validate(rect())  # type: ignore[arg-type]
    with pytest.raises(MorphologyError, match="root: the root must be a Module"):
        validate(Morphology("rect"))  # type: ignore[arg-type]


@SETTINGS
@given(morphologies())
def test_generated_trees_are_valid(m: Morphology) -> None:
    validate(m)


# --------------------------------------------------------------------------- reading errors


def doc() -> dict:
    return copy.deepcopy(to_dict(sample()))


def edit(path: list, value: object = None, *, delete: bool = False) -> dict:
    """A copy of the sample document with one key changed or deleted."""
    d = doc()
    node = d
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


FRONT = ["root", "children", "front"]


@pytest.mark.parametrize(
    ("document", "words"),
    [
        ([1, 2], ["document", "JSON object", "array"]),
        (None, ["document", "JSON object", "null"]),
        (edit(["format"], "qdmod.other"), ["format", "'qdmod.other'", FORMAT]),
        (edit(["format"], delete=True), ["missing key 'format'"]),
        (edit(["version"], 2), ["version 2"]),
        (edit(["version"], "1"), ["version '1'"]),
        (edit(["version"], True), ["version True"]),
        (edit(["version"], delete=True), ["version missing"]),
        (edit(["root"], delete=True), ["missing key 'root'"]),
        (edit(["extra"], 1), ["unknown key 'extra'"]),
        (edit(["root"], "rect"), ["root", "JSON object", "string"]),
        (edit(["root", "type"], delete=True), ["root", "missing key 'type'"]),
        (edit(["root", "rotation"], delete=True), ["root", "missing key 'rotation'"]),
        (edit(["root", "children"], delete=True), ["root", "missing key 'children'"]),
        (edit(["root", "children"], []), ["root: children", "JSON object", "array"]),
        (edit(["root", "colour"], "red"), ["root", "unknown key 'colour'"]),
        (edit(["root", "type"], 5), ["root", "type must be a string", "int"]),
        (edit(["root", "type"], "servo"), ["root", "must be a 'rect'"]),
        (edit([*FRONT, "type"], "wheel"), ["root.front", "unknown module type 'wheel'"]),
        (edit([*FRONT, "rotation"], "1"), ["root.front", "rotation", "string"]),
        (edit([*FRONT, "rotation"], True), ["root.front", "rotation", "boolean"]),
        (edit([*FRONT, "rotation"], 1.0), ["root.front", "rotation", "float"]),
        (edit([*FRONT, "rotation"], 7), ["root.front", "rotation", "0..3", "7"]),
        (edit([*FRONT, "controller"], delete=True), ["root.front", "without a controller"]),
        (edit([*FRONT, "controller"], None), ["root.front: controller", "null"]),
        (edit([*FRONT, "controller", "phase"], delete=True),
         ["root.front: controller", "missing key 'phase'"]),
        (edit([*FRONT, "controller", "gain"], 1.0),
         ["root.front: controller", "unknown key 'gain'"]),
        (edit([*FRONT, "controller", "phase"], "0.1"), ["root.front", "phase", "number"]),
        (edit([*FRONT, "controller", "phase"], False), ["root.front", "phase", "number"]),
        (edit([*FRONT, "controller", "phase"], math.nan), ["root.front", "phase", "NaN"]),
        (edit([*FRONT, "controller", "frequency"], 3.0), ["root.front", "frequency", "3.0"]),
        (edit([*FRONT, "controller", "offset"], math.inf), ["root.front", "offset"]),
        (edit(["root", "children", "top", "controller"], doc()["root"]["children"]["front"]
              ["controller"]), ["root.top", "rect module must not have a controller"]),
        (edit([*FRONT, "children", "top"], to_dict(sample())["root"]["children"]["top"]),
         ["root.front.top", "face 'top'", "servo"]),
        (edit(["root", "children", "top", "children", "back"],
              to_dict(sample())["root"]["children"]["top"]),
         ["root.top.back", "face 'back'", "non-root rect"]),
    ],
)
def test_reading_errors_name_the_problem(document: object, words: list[str]) -> None:
    with pytest.raises(MorphologyError) as info:
        from_dict(document)
    for word in words:
        assert word in str(info.value), (word, str(info.value))
    if isinstance(document, dict):
        with pytest.raises(MorphologyError):
            from_json(json.dumps(document))


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("", ["malformed morphology JSON"]),
        ("{", ["malformed morphology JSON"]),
        ('{"format": "qdmod.morphology",}', ["malformed morphology JSON"]),
        ("[" * 100_000 + "]" * 100_000, ["malformed morphology JSON"]),
        ("3", ["JSON object", "int"]),
    ],
)
def test_malformed_text(text: str, words: list[str]) -> None:
    with pytest.raises(MorphologyError) as info:
        from_json(text)
    for word in words:
        assert word in str(info.value)


def test_non_text_input() -> None:
    with pytest.raises(MorphologyError, match="must be text"):
        from_json(None)  # type: ignore[arg-type]
    assert from_json(to_json(sample()).encode()) == sample()


def test_deeply_nested_document_is_an_error_not_a_crash() -> None:
    node: dict = {"type": "rect", "rotation": 0, "children": {}}
    for _ in range(5000):
        node = {"type": "rect", "rotation": 0, "children": {"front": node}}
    with pytest.raises(MorphologyError):
        from_dict({"format": FORMAT, "version": VERSION, "root": node})


def test_reading_can_enforce_limits() -> None:
    text = to_json(chain(5))
    assert from_json(text).depth() == 5
    with pytest.raises(MorphologyError, match="max_depth=4"):
        from_json(text, max_depth=4)
    with pytest.raises(MorphologyError, match="max_modules=3"):
        from_json(text, max_modules=3)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5) | st.floats(allow_nan=True)
    | st.sampled_from(["rect", "servo", "front", "top", "back", FORMAT]),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.sampled_from(["format", "version", "root", "type", "rotation",
                                       "children", "controller", "front", "left", "back",
                                       *PARAMETERS]), inner, max_size=5),
    max_leaves=30,
)


@SETTINGS
@given(json_values)
def test_arbitrary_data_gives_a_morphology_or_a_morphology_error(value: object) -> None:
    for document in (value, {"format": FORMAT, "version": VERSION, "root": value}):
        try:
            m = from_dict(document)
        except MorphologyError:
            continue
        validate(m, max_modules=None, max_depth=None)


@SETTINGS
@given(morphologies(max_modules=6), st.data())
def test_corrupted_documents_give_a_morphology_error(m: Morphology,
                                                     data: st.DataObject) -> None:
    d = to_dict(m)
    objects = []
    stack = [d]
    while stack:
        obj = stack.pop()
        if obj:
            objects.append(obj)
        stack.extend(v for v in obj.values() if isinstance(v, dict))
    target = data.draw(st.sampled_from(objects))
    key = data.draw(st.sampled_from(sorted(target)))
    if data.draw(st.booleans()):
        del target[key]
    else:
        target[key] = data.draw(json_values)
    try:
        back = from_dict(d)
    except MorphologyError:
        return
    validate(back, max_modules=None, max_depth=None)


def test_a_face_with_two_children_is_an_error_naming_the_key() -> None:
    text = to_json(sample())
    top = text.index('"top":')
    # The root's "top" child written a second time, as a second "front": json would
    # keep the last "front" and silently drop the servo and its child.
    child = text[top + len('"top":'):text.index("}", text.index("children", top)) + 2]
    twice = text[:top] + '"front":' + child + "," + text[top:]
    with pytest.raises(MorphologyError, match="holds the key 'front' twice"):
        from_json(twice)
    assert from_json(text) == sample()
