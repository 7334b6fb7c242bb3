"""qdmod's import graph, read from the source with :mod:`ast` (nothing is imported).

Every ``import`` and ``from ... import`` under ``qdmod/`` is an arrow, the deferred ones
inside functions included; relative imports are resolved, and ``from pkg import name``
points at the submodule ``pkg.name`` when there is one, else at ``pkg`` itself. An
import under ``if TYPE_CHECKING:`` is an arrow *for the type checker only*: it is
counted and listed apart, and is never part of a run-time circle. Importing
``a.b.c`` also runs ``a`` and ``a.b``; those implicit arrows to the enclosing
packages are not drawn (every module would otherwise point at ``qdmod/__init__``).

The deprecated alias modules left behind by moves (``qdmod/checkpoint.py`` and the
other one-line ``sys.modules[__name__] = _moved`` modules, and ``qdmod.logging``)
are not nodes: an import of one is an arrow to the module it stands for.

A *room* is a top-level module or package of qdmod (``qdmod.optimizer``,
``qdmod.lineage``); ``qdmod`` itself, the package's ``__init__``, is the room
``qdmod`` — the public facade. The rooms stand on the floors of :data:`LAYERS`, from
the ground floor up; an arrow *runs back up* when its importing module's room stands
on a lower floor than the imported module's room.

Figures (issue 30, "measured": 0 import circles, at most 5 arrows running back up)::

    python -m benchmarks.import_graph [--list]
"""

from __future__ import annotations

import argparse
import ast
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "qdmod"

#: The floors, from the ground floor up; each a group of rooms (see the module's
#: docstring). A room may import rooms on its own floor or below.
LAYERS: tuple[tuple[str, ...], ...] = (
    # ground floor: errors, optional dependencies, argument checks, versions, the registry
    ("errors", "optional", "checks", "versions", "registry"),
    # the data every other part exchanges, and state as data only (checkpoints)
    ("individuals", "descriptor_space", "cores", "metrics", "state_encoding"),
    # the contracts: a representation, a task, an optimizer's callback
    ("representation", "task", "callbacks"),
    # parts that fill the contracts
    ("representations", "strategies", "evaluation", "lineage", "tasks"),
    # the run folder: state, files, lock, manifest, checkpoints, the arguments a run takes
    ("run",),
    # the loop
    ("optimizer",),
    # reading finished runs
    ("analysis",),
    # the modular-robot benchmark (a task, its physics, replay and audit)
    ("robots",),
    # the Rerun viewer
    ("viewer",),
    # the paper's experiments
    ("paper",),
    # the command line and the public facade
    ("cli", "qdmod"),
)

#: Deprecated packages kept as aliases of the package they moved to, by name (the
#: one-line ``sys.modules[__name__] = _moved`` modules are found by reading them).
PACKAGE_ALIASES = {"qdmod.logging": "qdmod.viewer"}


@dataclass(frozen=True)
class Arrow:
    """One import: ``source`` imports ``target`` at ``line``.

    ``deferred`` when inside a function, ``type_only`` when under ``if TYPE_CHECKING:``.
    """

    source: str
    target: str
    line: int
    deferred: bool
    type_only: bool

    def text(self) -> str:
        """The arrow as listed, e.g. ``qdmod.a -> qdmod.b (a.py:12, deferred)``."""
        path = module_path(self.source).relative_to(ROOT)
        kind = ", type only" if self.type_only else ", deferred" if self.deferred else ""
        return f"{self.source} -> {self.target} ({path}:{self.line}{kind})"


@dataclass
class Graph:
    """The module graph: its modules and its arrows (a self-import is no arrow)."""

    modules: set[str]
    arrows: list[Arrow] = field(default_factory=list)

    def edges(self, *, run_time: bool = True) -> set[tuple[str, str]]:
        """The distinct (source, target) module pairs, run-time only or all."""
        return {(a.source, a.target) for a in self.arrows
                if a.source != a.target and not (run_time and a.type_only)}

    def room_edges(self, *, run_time: bool = True) -> set[tuple[str, str]]:
        """The distinct (source, target) room pairs between different rooms."""
        pairs = {(room(s), room(t)) for s, t in self.edges(run_time=run_time)}
        return {(s, t) for s, t in pairs if s != t}

    def rooms(self) -> set[str]:
        """Every room."""
        return {room(m) for m in self.modules}

    def upward(self, *, run_time: bool = True) -> list[Arrow]:
        """The imports from a room on a lower floor to a room on a higher one.

        One per import statement; an *arrow* back up is a distinct (source, target)
        pair of modules among them.
        """
        return sorted((a for a in self.arrows if not (run_time and a.type_only)
                       and floor(room(a.source)) < floor(room(a.target))),
                      key=lambda a: (a.source, a.line))


def module_path(name: str) -> Path:
    """The file of module ``name`` (``qdmod.lineage`` is ``qdmod/lineage/__init__.py``)."""
    base = ROOT.joinpath(*name.split("."))
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def module_name(path: Path) -> str:
    """The dotted name of the module at ``path``."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def room(module: str) -> str:
    """The room of ``module``: ``qdmod.lineage.store`` -> ``lineage``; ``qdmod`` -> ``qdmod``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def floor(name: str) -> int:
    """The floor of room ``name``, 0 the ground floor."""
    for level, rooms in enumerate(LAYERS):
        if name in rooms:
            return level
    raise KeyError(f"room {name!r} stands on no floor of LAYERS")


def alias_target(tree: ast.Module) -> str | None:
    """The module a ``sys.modules[__name__] = _moved`` alias module stands for, if one."""
    assigns_self = any(
        isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Subscript) and isinstance(t.slice, ast.Name)
            and t.slice.id == "__name__" for t in node.targets)
        for node in tree.body)
    if not assigns_self:
        return None
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                if alias.asname == "_moved":
                    return f"{node.module}.{alias.name}"
    return None


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(node: ast.AST, *, deferred: bool = False, type_only: bool = False,
             ) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool, bool]]:
    """Every import statement under ``node``, with whether it is deferred / type only."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.Import | ast.ImportFrom):
            yield child, deferred, type_only
        elif isinstance(child, ast.If) and _is_type_checking(child.test):
            for statement in child.body:
                yield from _imports(ast.Module(body=[statement], type_ignores=[]),
                                    deferred=deferred, type_only=True)
            for statement in child.orelse:
                yield from _imports(ast.Module(body=[statement], type_ignores=[]),
                                    deferred=deferred, type_only=type_only)
        else:
            inner = deferred or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef
                                           | ast.Lambda)
            yield from _imports(child, deferred=inner, type_only=type_only)


def _existing(name: str, modules: set[str]) -> str | None:
    """``name`` if it is a module, else its nearest enclosing module, else None."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def _targets(statement: ast.Import | ast.ImportFrom, source: str, is_package: bool,
             modules: set[str]) -> Iterable[str]:
    if isinstance(statement, ast.Import):
        for alias in statement.names:
            if alias.name.split(".")[0] == "qdmod":
                found = _existing(alias.name, modules)
                if found:
                    yield found
        return
    if statement.level:
        package = source if is_package else source.rpartition(".")[0]
        for _ in range(statement.level - 1):
            package = package.rpartition(".")[0]
        base = ".".join(p for p in (package, statement.module or "") if p)
    else:
        base = statement.module or ""
    if base.split(".")[0] != "qdmod":
        return
    for alias in statement.names:
        found = _existing(f"{base}.{alias.name}", modules) if alias.name != "*" else None
        if found != f"{base}.{alias.name}":
            found = _existing(base, modules)
        if found:
            yield found


def build(package: Path = PACKAGE) -> Graph:
    """Read every module under ``package`` and draw its import graph."""
    trees = {module_name(p): (p, ast.parse(p.read_text(), str(p)))
             for p in sorted(package.rglob("*.py"))}
    aliases = dict(PACKAGE_ALIASES)
    aliases.update({name: target for name, (_, tree) in trees.items()
                    if (target := alias_target(tree)) is not None})
    every = set(trees)
    modules = {m for m in every if not any(m == a or m.startswith(a + ".") for a in aliases)}
    graph = Graph(modules)
    for source in sorted(modules):
        path, tree = trees[source]
        for statement, deferred, type_only in _imports(tree):
            for target in _targets(statement, source, path.name == "__init__.py", every):
                target = aliases.get(target, target)
                arrow = Arrow(source, target, statement.lineno, deferred, type_only)
                if target != source and arrow not in graph.arrows:
                    graph.arrows.append(arrow)
    return graph


def circles(edges: Iterable[tuple[str, str]]) -> list[list[str]]:
    """The strongly connected components of more than one node, each sorted (Tarjan)."""
    successors: dict[str, list[str]] = {}
    for s, t in edges:
        successors.setdefault(s, []).append(t)
        successors.setdefault(t, [])
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        # iterative depth-first search, so a deep graph needs no recursion limit
        work = [(node, iter(successors[node]))]
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        while work:
            current, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[current])
                if low[current] == index[current]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == current:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(successors[child])))
            elif child in on_stack:
                low[current] = min(low[current], index[child])

    for node in sorted(successors):
        if node not in index:
            visit(node)
    return sorted(found)


def circle_arrows(graph: Graph, circle: list[str], *, by_room: bool = False) -> list[Arrow]:
    """The run-time arrows that stay inside ``circle`` (modules, or rooms)."""
    members = set(circle)
    key = room if by_room else (lambda m: m)
    return sorted((a for a in graph.arrows if not a.type_only and key(a.source) in members
                   and key(a.target) in members and key(a.source) != key(a.target)),
                  key=lambda a: (a.source, a.line))


def figures(graph: Graph) -> dict[str, int]:
    """The counts: modules, rooms, floors, arrows, circles, arrows running back up."""
    return {
        "modules": len(graph.modules),
        "rooms": len(graph.rooms()),
        "floors": len(LAYERS),
        "module arrows (run time)": len(graph.edges()),
        "module arrows (type only)": len(graph.edges(run_time=False) - graph.edges()),
        "room arrows (run time)": len(graph.room_edges()),
        "module circles (run time)": len(circles(graph.edges())),
        "module circles (type only included)": len(circles(graph.edges(run_time=False))),
        "room circles (run time)": len(circles(graph.room_edges())),
        "room circles (type only included)": len(circles(graph.room_edges(run_time=False))),
        "arrows back up (run time)": len({(a.source, a.target) for a in graph.upward()}),
        "arrows back up (type only included)": len(
            {(a.source, a.target) for a in graph.upward(run_time=False)}),
    }


def main(argv: list[str] | None = None) -> None:
    """Print the figures; with ``--list``, the circles and the arrows running back up."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true",
                        help="list the circles and the arrows running back up")
    args = parser.parse_args(argv)
    graph = build()
    for name, value in figures(graph).items():
        print(f"{name:38} {value:5d}")
    if args.list:
        for circle in circles(graph.edges()):
            print("module circle:", " <-> ".join(circle))
            for arrow in circle_arrows(graph, circle):
                print("   ", arrow.text())
        for circle in circles(graph.room_edges()):
            print("room circle:", " <-> ".join(circle))
            for arrow in circle_arrows(graph, circle, by_room=True):
                print("   ", arrow.text())
        for arrow in graph.upward(run_time=False):
            print(f"back up ({room(arrow.source)} -> {room(arrow.target)}):", arrow.text())


if __name__ == "__main__":
    main()
