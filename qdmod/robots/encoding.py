"""A stable, versioned JSON form of :class:`~qdmod.robots.morphology.Morphology`.

Schema (version 1)
------------------
A document is one JSON object::

    {
      "format": "qdmod.morphology",
      "version": 1,
      "root": NODE
    }

and every ``NODE`` is an object with exactly these keys::

    {
      "type": "rect" | "servo",
      "rotation": 0 | 1 | 2 | 3,           # quarter turns about the connection axis
      "controller": {                      # servos only; absent on a rect
        "amplitude": float, "frequency": float, "phase": float, "offset": float
      },
      "children": {FACE: NODE, ...}        # possibly empty; FACE is a face name
    }

Faces are those of :func:`qdmod.robots.modules.free_face_names`: a Rect offers
``front``, ``left``, ``right`` and ``top`` (and ``back`` on the root only), a servo
``front``, ``left`` and ``right``. Controller values must be finite and within
:data:`qdmod.robots.controller.BOUNDS`; integers are accepted and read as floats.
Unknown keys, booleans where numbers are expected and non-integral rotations are
rejected. Floats are written with Python's shortest round-tripping ``repr``, so
``from_json(to_json(m)) == m`` holds bit for bit.

Readers reject any other ``format`` or ``version``; a future version 2 will come with a
reader for version 1 documents.

Canonical form
--------------
:func:`canonical_json` is the document with sorted keys (hence sorted faces) and no
whitespace; :func:`canonical_hash` is its SHA-256. Both depend only on the body and the
controllers, not on the order in which children were attached. They are what
``Morphology.__eq__`` and ``Morphology.__hash__`` compare, so the writer
(:func:`to_dict`, :func:`to_json`, :func:`canonical_json`, :func:`body_json`,
:func:`canonical_hash`) is defined beside the tree in :mod:`qdmod.robots.morphology`
and re-exported here.

Validation
----------
:func:`validate` checks a tree in memory and raises :class:`MorphologyError` naming the
problem and where it is, as the path of faces from the root (``"root.front.left"``).
:func:`from_dict` and :func:`from_json` check the document's shape, then run
:func:`validate` (size and depth limits only when asked for). Whatever the limits, a
document nesting modules deeper than :data:`MAX_DOCUMENT_DEPTH` is rejected. Every
problem with the input, whatever it is (text that is not JSON, wrong types, NaN,
numbers too large for a float, cycles in a tree in memory), is a
:class:`MorphologyError`; :func:`to_json` raises one too for a tree it cannot write.
"""

from __future__ import annotations

import json
import math
from typing import Any

from qdmod.checks import is_integer, is_real
from qdmod.errors import MorphologyError as MorphologyError  # re-exported, see qdmod.errors
from qdmod.robots.controller import BOUNDS, PARAMETERS, WaveController
from qdmod.robots.modules import MODULE_TYPES, RECT, free_face_names
from qdmod.robots.morphology import FORMAT as FORMAT
from qdmod.robots.morphology import (
    MAX_DEPTH,
    MAX_MODULES,
    Module,
    Morphology,
    child_faces,
    shown_value,
)
from qdmod.robots.morphology import VERSION as VERSION
from qdmod.robots.morphology import body_json as body_json
from qdmod.robots.morphology import canonical_hash as canonical_hash
from qdmod.robots.morphology import canonical_json as canonical_json
from qdmod.robots.morphology import to_dict as to_dict
from qdmod.robots.morphology import to_json as to_json

#: Deepest module a document may hold, whatever ``max_depth`` (the paper's limit is 4):
#: deeper documents are rejected before they can exhaust Python's recursion limit in
#: the code that reads, writes and copies trees.
MAX_DOCUMENT_DEPTH = 100

_DOCUMENT_KEYS = frozenset({"format", "version", "root"})
_NODE_KEYS = frozenset({"type", "rotation", "children", "controller"})
_REQUIRED_NODE_KEYS = ("type", "rotation", "children")


# --------------------------------------------------------------------------- validation


def _as_float(value: Any) -> float:
    """A real number as a float; ints too large for a float become +-inf."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _check_value(name: str, value: Any, path: str, number: str) -> float:
    """One controller value: a real number, not NaN, within :data:`BOUNDS`."""
    if not is_real(value):
        raise MorphologyError(f"{path}: controller {name} must be a number, got {number}")
    as_float = _as_float(value)
    if math.isnan(as_float):
        raise MorphologyError(f"{path}: controller {name} is NaN")
    lo, hi = BOUNDS[name]
    if not lo <= as_float <= hi:
        raise MorphologyError(
            f"{path}: controller {name} = {shown_value(value)} is out of bounds [{lo}, {hi}]"
        )
    return as_float


def _check_kind(module: Module, path: str, is_root: bool) -> None:
    if not isinstance(module.kind, str) or module.kind not in MODULE_TYPES:
        raise MorphologyError(
            f"{path}: unknown module type {shown_value(module.kind)} (valid types: "
            f"{', '.join(MODULE_TYPES)})"
        )
    if is_root and module.kind != RECT:
        raise MorphologyError(f"{path}: the root must be a {RECT!r} module, got {module.kind!r}")


def _check_rotation(module: Module, path: str) -> None:
    rotation = module.rotation
    if not is_integer(rotation) or not 0 <= rotation <= 3:
        raise MorphologyError(
            f"{path}: rotation must be an int in 0..3 (quarter turns), got {shown_value(rotation)}"
        )


def _check_controller(module: Module, path: str) -> None:
    controller = module.controller
    if module.kind == RECT:
        if controller is not None:
            raise MorphologyError(f"{path}: a rect module must not have a controller")
        return
    if controller is None:
        raise MorphologyError(f"{path}: servo module without a controller")
    if not isinstance(controller, WaveController):
        raise MorphologyError(
            f"{path}: controller must be a WaveController, got {type(controller).__name__}"
        )
    for name in PARAMETERS:
        value = getattr(controller, name)
        _check_value(name, value, path, shown_value(value))


def _owner(kind: str, is_root: bool) -> str:
    if is_root:
        return "the root rect"
    return "a non-root rect" if kind == RECT else f"a {kind}"


def _check_children(module: Module, path: str, is_root: bool) -> None:
    if not isinstance(module.children, dict):
        raise MorphologyError(
            f"{path}: children must be a dict of face name to Module, "
            f"got {type(module.children).__name__}"
        )
    offered = free_face_names(module.kind, is_root)
    for face, child in module.children.items():
        if not isinstance(face, str):
            raise MorphologyError(f"{path}: face names must be strings, got {shown_value(face)}")
        if face not in offered:
            raise MorphologyError(
                f"{path}.{face}: face {shown_value(face)} is not offered by "
                f"{_owner(module.kind, is_root)} "
                f"(faces: {', '.join(offered)})"
            )
        if not isinstance(child, Module):
            raise MorphologyError(
                f"{path}.{face}: child must be a Module, got {type(child).__name__}"
            )


def _check_module(module: Module, path: str, is_root: bool) -> None:
    _check_kind(module, path, is_root)
    _check_rotation(module, path)
    _check_controller(module, path)
    _check_children(module, path, is_root)


def validate(
    m: Morphology,
    max_modules: int | None = MAX_MODULES,
    max_depth: int | None = MAX_DEPTH,
) -> None:
    """Checks that ``m`` is a well-formed genome within the limits.

    Checked, module by module from the root: the root is a Rect; every type is known;
    every child hangs from a face its parent offers ("back" only on the root); every
    rotation is an int in 0..3 (not a bool); every servo has a
    :class:`~qdmod.robots.controller.WaveController` whose values are finite and within
    :data:`~qdmod.robots.controller.BOUNDS`, and no Rect has one; no module appears
    twice (shared or cyclic subtrees). Then the limits: depth (the root has depth 0)
    and number of modules.

    Parameters
    ----------
    m : Morphology
        The genome.
    max_modules : int or None
        Largest allowed number of modules; None means no limit.
    max_depth : int or None
        Largest allowed depth; None means no limit.

    Raises
    ------
    MorphologyError
        At the first problem found, naming it and its path (e.g. ``"root.front.left"``).
    """
    if not isinstance(m, Morphology):
        raise MorphologyError(f"expected a Morphology, got {type(m).__name__}")
    if not isinstance(m.root, Module):
        raise MorphologyError(f"root: the root must be a Module, got {type(m.root).__name__}")
    seen: set[int] = set()
    stack: list[tuple[Module, str, int]] = [(m.root, "root", 0)]
    while stack:
        module, path, depth = stack.pop()
        if id(module) in seen:
            raise MorphologyError(f"{path}: module appears more than once (shared or cyclic)")
        seen.add(id(module))
        if max_depth is not None and depth > max_depth:
            raise MorphologyError(f"{path}: depth {depth} exceeds max_depth={max_depth}")
        _check_module(module, path, depth == 0)
        for face in reversed(child_faces(module, depth == 0)):
            stack.append((module.children[face], f"{path}.{face}", depth + 1))
    if max_modules is not None and len(seen) > max_modules:
        raise MorphologyError(
            f"root: morphology has {len(seen)} modules, more than max_modules={max_modules}"
        )


# --------------------------------------------------------------------------- reading


def _type_name(value: Any) -> str:
    names = {dict: "object", list: "array", str: "string", bool: "boolean"}
    return "null" if value is None else names.get(type(value), type(value).__name__)


def _require_object(value: Any, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise MorphologyError(f"{what} must be a JSON object, got {_type_name(value)}")
    return value


def _check_keys(obj: dict[str, Any], allowed: frozenset[str], required: tuple[str, ...],
                what: str) -> None:
    missing = [k for k in required if k not in obj]
    if missing:
        raise MorphologyError(f"{what}: missing key {missing[0]!r}")
    unknown = sorted(k if isinstance(k, str) else shown_value(k) for k in obj if k not in allowed)
    if unknown:
        raise MorphologyError(f"{what}: unknown key {unknown[0]!r}")


def _parse_controller(value: Any, path: str) -> WaveController:
    obj = _require_object(value, f"{path}: controller")
    params = frozenset(PARAMETERS)
    _check_keys(obj, params, PARAMETERS, f"{path}: controller")
    for name in PARAMETERS:
        if isinstance(obj[name], float) and math.isinf(obj[name]):
            raise MorphologyError(f"{path}: controller {name} is {shown_value(obj[name])}, "
                                  "must be finite")
        _check_value(name, obj[name], path, _type_name(obj[name]))
    try:
        return WaveController(*(obj[name] for name in PARAMETERS))
    except ValueError as error:
        raise MorphologyError(f"{path}: {error}") from None


def _short_path(path: str) -> str:
    """A path of faces, its middle cut out when it is long."""
    return path if len(path) <= 60 else f"{path[:25]}...{path[-25:]}"


def _parse_node(value: Any, path: str, depth: int = 0) -> Module:
    if depth > MAX_DOCUMENT_DEPTH:
        raise MorphologyError(
            f"{_short_path(path)}: module at depth {depth} is nested deeper than a "
            f"morphology document may be ({MAX_DOCUMENT_DEPTH})"
        )
    node = _require_object(value, path)
    _check_keys(node, _NODE_KEYS, _REQUIRED_NODE_KEYS, path)
    kind, rotation = node["type"], node["rotation"]
    if not isinstance(kind, str):
        raise MorphologyError(f"{path}: type must be a string, got {_type_name(kind)}")
    if not is_integer(rotation):
        raise MorphologyError(
            f"{path}: rotation must be an int in 0..3, got {_type_name(rotation)} "
            f"{shown_value(rotation)}"
        )
    children = _require_object(node["children"], f"{path}: children")
    controller = None
    if "controller" in node:
        controller = _parse_controller(node["controller"], path)
    return Module(
        kind,
        int(rotation),
        controller,
        {face: _parse_node(child, f"{path}.{face}", depth + 1)
         for face, child in children.items()},
    )


def from_dict(
    d: Any,
    max_modules: int | None = None,
    max_depth: int | None = None,
) -> Morphology:
    """Reads a morphology from its JSON document (as Python data).

    Parameters
    ----------
    d : dict
        A document as written by :func:`to_dict`.
    max_modules, max_depth : int, optional
        Limits to enforce as well (see :func:`validate`); None (the default) checks the
        structure only.

    Returns
    -------
    Morphology
        A new tree, validated.

    Raises
    ------
    MorphologyError
        For a wrong format or version, a missing or unknown key, a value of the wrong
        type, or any problem :func:`validate` reports.
    """
    doc = _require_object(d, "morphology document")
    if doc.get("format") != FORMAT:
        if "format" not in doc:
            raise MorphologyError(f"morphology document: missing key 'format' ({FORMAT!r})")
        raise MorphologyError(
            f"not a morphology document: format is {shown_value(doc['format'])}, "
            f"expected {FORMAT!r}"
        )
    version = doc.get("version")
    if not is_integer(version) or version != VERSION:
        what = "missing" if "version" not in doc else shown_value(version)
        raise MorphologyError(
            f"unsupported morphology version {what} (this reader reads version {VERSION})"
        )
    _check_keys(doc, _DOCUMENT_KEYS, ("format", "version", "root"), "morphology document")
    try:
        morphology = Morphology(_parse_node(doc["root"], "root"))
    except RecursionError:
        raise MorphologyError("morphology document is nested too deeply") from None
    validate(morphology, max_modules=max_modules, max_depth=max_depth)
    return morphology


class _DuplicateKey(Exception):
    """A key that a JSON object of a morphology document holds twice."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """The ``object_pairs_hook`` of ``json.loads``: the object, refusing a key twice.

    Plain ``json`` keeps the last value of a repeated key, which silently drops a child
    module.
    """
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def from_json(
    text: str | bytes,
    max_modules: int | None = None,
    max_depth: int | None = None,
) -> Morphology:
    """Reads a morphology from JSON text (see :func:`from_dict`).

    Parameters
    ----------
    text : str or bytes
        JSON text as written by :func:`to_json`.
    max_modules, max_depth : int, optional
        Limits to enforce as well; None checks the structure only.

    Returns
    -------
    Morphology
        A new tree, validated.

    Raises
    ------
    MorphologyError
        For text that is not JSON, an object holding a key twice (a face with two
        children), and for everything :func:`from_dict` rejects.
    """
    if not isinstance(text, str | bytes | bytearray):
        raise MorphologyError(f"morphology JSON must be text, got {type(text).__name__}")
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except _DuplicateKey as duplicate:
        raise MorphologyError(f"morphology JSON holds the key {duplicate.args[0]!r} twice "
                              f"in one object (e.g. two children on one face)") from None
    except (ValueError, RecursionError) as error:
        raise MorphologyError(f"malformed morphology JSON: {error}") from None
    return from_dict(data, max_modules=max_modules, max_depth=max_depth)
