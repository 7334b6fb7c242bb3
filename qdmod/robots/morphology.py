"""The morphology genome: a tree of modules rooted at one Rect, with the servos' controllers.

A :class:`Morphology` is the genome of the robot benchmark. Its nodes are
:class:`Module` objects; each child hangs from one named face of its parent (see
:mod:`qdmod.robots.modules`), turned by ``rotation`` quarter turns about the connection
axis. Servo modules carry a :class:`~qdmod.robots.controller.WaveController`.

Trees are plain mutable data; operators work on copies (:meth:`Morphology.copy`).
Equality and hashing use the canonical form written here (:func:`canonical_json`, the
document of :mod:`qdmod.robots.encoding` with sorted keys), so two trees describing the
same body and controllers are equal whatever order their children were added in. The
writer lives beside the tree because the tree's identity is its canonical form; reading
and validating documents is :mod:`qdmod.robots.encoding`'s, which re-exports the writer.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from numbers import Real
from typing import Any

from qdmod.checks import is_integer, shown
from qdmod.errors import MorphologyError
from qdmod.robots.controller import PARAMETERS, WaveController
from qdmod.robots.modules import RECT, SERVO, free_face_names

#: The paper's limits: at most 20 modules, depth at most 4 (the root has depth 0).
MAX_MODULES = 20
MAX_DEPTH = 4

#: Value of the document's "format" key (see :mod:`qdmod.robots.encoding`).
FORMAT = "qdmod.morphology"
#: The schema version written and read.
VERSION = 1


@dataclass(eq=False)
class Module:
    """One node of the tree.

    Attributes
    ----------
    kind : str
        "rect" or "servo".
    rotation : int
        Quarter turns (0..3) about the connection axis.
    controller : WaveController or None
        The servo's controller; None for a Rect.
    children : dict of str to Module
        Child modules by the face of this module they are attached to.
    """

    kind: str
    rotation: int = 0
    controller: WaveController | None = None
    children: dict[str, Module] = field(default_factory=dict)

    def copy(self) -> Module:
        """A deep copy of this subtree (controllers are immutable and shared)."""
        return Module(
            self.kind,
            self.rotation,
            self.controller,
            {face: child.copy() for face, child in self.children.items()},
        )

    def size(self) -> int:
        """Number of modules in this subtree."""
        return 1 + sum(child.size() for child in self.children.values())

    def height(self) -> int:
        """Depth of the deepest module below this one (0 for a leaf)."""
        return max((1 + c.height() for c in self.children.values()), default=0)


@dataclass(frozen=True)
class Site:
    """A place in a tree: the parent module and the face (for :meth:`Morphology.sites`)."""

    parent: Module
    face: str
    depth: int  # depth a module attached here would have


@dataclass(eq=False)
class Morphology:
    """A robot genome: the root Rect and everything attached to it.

    Parameters
    ----------
    root : Module
        Must be a Rect.
    """

    root: Module = field(default_factory=lambda: Module(RECT))

    def copy(self) -> Morphology:
        """A deep copy."""
        return Morphology(self.root.copy())

    def walk(self) -> Iterator[tuple[Module, Module | None, str | None, int]]:
        """Every module, depth first with faces in the module's face order.

        Yields ``(module, parent, face, depth)``; the root has parent and face None.
        """
        stack: list[tuple[Module, Module | None, str | None, int]] = [(self.root, None, None, 0)]
        while stack:
            module, parent, face, depth = stack.pop()
            yield module, parent, face, depth
            order = [f for f in free_face_names(module.kind, parent is None)
                     if f in module.children]
            order += sorted(set(module.children) - set(order))  # invalid faces last
            for f in reversed(order):
                stack.append((module.children[f], module, f, depth + 1))

    def modules(self) -> list[Module]:
        """All modules, in :meth:`walk` order."""
        return [m for m, _, _, _ in self.walk()]

    def size(self) -> int:
        """Number of modules."""
        return self.root.size()

    def depth(self) -> int:
        """Depth of the deepest module (0 for a lone root)."""
        return self.root.height()

    def counts(self) -> tuple[int, int]:
        """``(number of Rect modules, number of Servo modules)`` in the genome.

        The descriptors of an evaluation count the modules *realised* in the
        simulator instead, which can be fewer (see the builder).
        """
        kinds = [m.kind for m in self.modules()]
        return kinds.count(RECT), kinds.count(SERVO)

    def servos(self) -> list[Module]:
        """The servo modules, in :meth:`walk` order (the order of the joints)."""
        return [m for m in self.modules() if m.kind == SERVO]

    def sites(self, max_depth: int = MAX_DEPTH) -> list[Site]:
        """Free faces where a module could be attached without exceeding ``max_depth``."""
        out = []
        for module, parent, _, depth in self.walk():
            if depth + 1 > max_depth:
                continue
            for face in free_face_names(module.kind, parent is None):
                if face not in module.children:
                    out.append(Site(module, face, depth + 1))
        return out

    def __eq__(self, other: object) -> bool:
        """Same canonical form; a tree that has none (e.g. cyclic) equals only itself."""
        if not isinstance(other, Morphology):
            return NotImplemented
        if self is other:
            return True
        try:
            return canonical_json(self) == canonical_json(other)
        except MorphologyError:
            return False

    def __hash__(self) -> int:
        """Hash of the canonical form (of the object's identity if it has none)."""
        try:
            return hash(canonical_hash(self))
        except MorphologyError:
            return id(self)


# --------------------------------------------------------------------------- canonical form


def shown_value(value: Any) -> str:
    """A genome's value for an error message: ``repr`` cut to 80 characters.

    An integer of more than 256 bits is named by its size, so that an int of thousands
    of digits cannot flood the message (:func:`qdmod.checks.shown`).
    """
    return shown(value, max_bits=256)


def _json_value(value: Any, path: str, field: str) -> Any:
    """A node's value as JSON can hold it (numpy numbers as Python ones), or an error."""
    if is_integer(value):
        return int(value)
    if isinstance(value, Real) and not isinstance(value, bool | int):
        value = float(value)
        if not math.isfinite(value):
            raise MorphologyError(f"{path}: {field} is {value}, which JSON cannot hold")
        return value
    if value is None or isinstance(value, str | bool):
        return value
    raise MorphologyError(
        f"{path}: {field} {shown_value(value)} (a {type(value).__name__}) cannot be written as JSON"
    )


def _controller_dict(controller: Any, path: str) -> dict[str, float]:
    if not isinstance(controller, WaveController):
        raise MorphologyError(
            f"{path}: controller must be a WaveController, got {type(controller).__name__}"
        )
    return {
        name: _json_value(getattr(controller, name), path, f"controller {name}")
        for name in PARAMETERS
    }


def child_faces(module: Module, is_root: bool) -> list[Any]:
    """The module's child faces: valid ones in face order, then any others sorted."""
    try:
        valid = [f for f in free_face_names(module.kind, is_root) if f in module.children]
    except (ValueError, TypeError):
        valid = []
    rest = sorted((f for f in module.children if f not in valid), key=repr)
    return valid + rest


def _node_dict(module: Any, is_root: bool, path: str, ancestors: set[int]) -> dict[str, Any]:
    if not isinstance(module, Module):
        raise MorphologyError(f"{path}: expected a Module, got {type(module).__name__}")
    if id(module) in ancestors:
        raise MorphologyError(f"{path}: the tree is cyclic (a module contains itself)")
    if not isinstance(module.children, dict):
        raise MorphologyError(
            f"{path}: children must be a dict of face name to Module, "
            f"got {type(module.children).__name__}"
        )
    for face in module.children:
        if not isinstance(face, str):
            raise MorphologyError(f"{path}: face names must be strings, got {shown_value(face)}")
    node: dict[str, Any] = {
        "type": _json_value(module.kind, path, "type"),
        "rotation": _json_value(module.rotation, path, "rotation"),
    }
    if module.controller is not None:
        node["controller"] = _controller_dict(module.controller, path)
    ancestors.add(id(module))
    node["children"] = {
        face: _node_dict(module.children[face], False, f"{path}.{face}", ancestors)
        for face in child_faces(module, is_root)
    }
    ancestors.discard(id(module))
    return node


def to_dict(m: Morphology) -> dict[str, Any]:
    """The JSON document of a morphology, as plain Python data.

    The tree is written as it is, without validation (see :func:`validate`); children
    appear in each module's face order.

    Parameters
    ----------
    m : Morphology
        The genome.

    Returns
    -------
    dict
        ``{"format": "qdmod.morphology", "version": 1, "root": {...}}``, see the
        module docstring.

    Raises
    ------
    MorphologyError
        If ``m`` cannot be written at all, naming the path: not a Morphology, a node
        that is not a :class:`~qdmod.robots.morphology.Module`, a controller that is
        not a :class:`~qdmod.robots.controller.WaveController`, a NaN or infinite
        value or one of a type JSON cannot hold, a face name that is not a string, a
        cycle, or a tree nested too deeply for Python's recursion limit.
    """
    if not isinstance(m, Morphology):
        raise MorphologyError(f"expected a Morphology, got {type(m).__name__}")
    try:
        root = _node_dict(m.root, True, "root", set())
    except RecursionError:
        raise MorphologyError("root: the tree is nested too deeply to be written") from None
    return {"format": FORMAT, "version": VERSION, "root": root}


def _dumps(m: Morphology, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`to_dict` (which leaves nothing JSON cannot hold)."""
    document = to_dict(m)
    try:
        return json.dumps(document, allow_nan=False, **kwargs)
    except RecursionError:
        raise MorphologyError("root: the tree is nested too deeply to be written") from None


def to_json(m: Morphology, indent: int | None = None) -> str:
    """The JSON text of a morphology (see :func:`to_dict`).

    Parameters
    ----------
    m : Morphology
        The genome.
    indent : int, optional
        Pretty-printing indent; None (the default) writes a single line.

    Returns
    -------
    str
        JSON text; floats round-trip exactly.

    Raises
    ------
    MorphologyError
        For what :func:`to_dict` rejects (a NaN controller value, a cycle ...),
        naming its path.
    """
    return _dumps(m, indent=indent)


def canonical_json(m: Morphology) -> str:
    """The canonical JSON text: sorted keys and faces, no whitespace.

    Two morphologies have the same canonical text if and only if they have the same
    modules, rotations, faces and controller values, whatever the order in which the
    children were attached.

    Parameters
    ----------
    m : Morphology
        The genome.

    Returns
    -------
    str
        Compact JSON text.

    Raises
    ------
    MorphologyError
        As :func:`to_json`.
    """
    return _dumps(m, sort_keys=True, separators=(",", ":"))


def body_json(m: Morphology) -> str:
    """The canonical JSON of the body alone: modules, rotations and faces, no controllers.

    Equal for two morphologies that differ only in their controllers' values.
    """

    def strip(node: dict[str, Any]) -> dict[str, Any]:
        return {
            "type": node["type"],
            "rotation": node["rotation"],
            "children": {face: strip(child) for face, child in node["children"].items()},
        }

    return json.dumps(strip(to_dict(m)["root"]), sort_keys=True, separators=(",", ":"))


def canonical_hash(m: Morphology) -> str:
    """SHA-256 of :func:`canonical_json`, as 64 hexadecimal digits.

    Parameters
    ----------
    m : Morphology
        The genome.

    Returns
    -------
    str
        A stable identifier of the body and its controllers.
    """
    return hashlib.sha256(canonical_json(m).encode("utf-8")).hexdigest()
