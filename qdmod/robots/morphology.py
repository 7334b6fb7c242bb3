"""The morphology genome: a tree of modules rooted at one Rect, with the servos' controllers.

A :class:`Morphology` is the genome of the robot benchmark. Its nodes are
:class:`Module` objects; each child hangs from one named face of its parent (see
:mod:`qdmod.robots.modules`), turned by ``rotation`` quarter turns about the connection
axis. Servo modules carry a :class:`~qdmod.robots.controller.WaveController`.

Trees are plain mutable data; operators work on copies (:meth:`Morphology.copy`).
Equality and hashing use the canonical form (:mod:`qdmod.robots.encoding`), so two
trees describing the same body and controllers are equal whatever order their children
were added in.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

from qdmod.robots.controller import WaveController
from qdmod.robots.modules import RECT, SERVO, free_face_names

#: The paper's limits: at most 20 modules, depth at most 4 (the root has depth 0).
MAX_MODULES = 20
MAX_DEPTH = 4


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
        from qdmod.errors import MorphologyError
        from qdmod.robots.encoding import canonical_json

        try:
            return canonical_json(self) == canonical_json(other)
        except MorphologyError:
            return False

    def __hash__(self) -> int:
        """Hash of the canonical form (of the object's identity if it has none)."""
        from qdmod.errors import MorphologyError
        from qdmod.robots.encoding import canonical_hash

        try:
            return hash(canonical_hash(self))
        except MorphologyError:
            return id(self)
