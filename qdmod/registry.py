"""One small registry of named things: strategies, tasks and terrains use it.

A :class:`Registry` maps names and their aliases to entries. Names are normalised once,
here (:meth:`Registry.normalise`: ``" Map_Elites "`` is ``"map-elites"``). An entry is
the object itself or ``"module:attribute"`` text naming it, imported the first time it
is loaded (:func:`load_entry_point`), so registering qdmod's own strategies imports
neither pyribs, pymoo nor DEAP. A plugin package registers by an entry point in its
``pyproject.toml`` under the registry's group (``qdmod.strategies``, ``qdmod.tasks``,
``qdmod.terrains``); the group is read, without importing anything, the first time a
name is asked that is not known.

This module imports nothing from qdmod (it is on the package's ground floor).
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable, Iterator
from importlib.metadata import entry_points
from typing import Any, Generic, TypeVar, cast

__all__ = ["Registry", "entry_point_path", "load_entry_point"]

T = TypeVar("T")


def load_entry_point(entry_point: str) -> Any:
    """The object that ``"module:attribute"`` names (the attribute may be dotted).

    Raises
    ------
    ImportError
        The module cannot be imported, or has no such attribute.
    ValueError
        ``entry_point`` is not ``"module:attribute"``.
    """
    module, colon, attribute = entry_point.partition(":")
    if not (colon and module.strip() and attribute.strip()):
        raise ValueError(f"entry point {entry_point!r} is not 'module:attribute'")
    try:
        return functools.reduce(getattr, attribute.strip().split("."),
                                importlib.import_module(module.strip()))
    except AttributeError as exc:
        raise ImportError(f"entry point {entry_point!r} does not exist ({exc})") from None


def entry_point_path(entry: Any) -> str:
    """``"module:qualname"`` of an object, or the text of an entry point, spaces removed."""
    if isinstance(entry, str):
        return entry.replace(" ", "")
    return f"{getattr(entry, '__module__', '?')}:{getattr(entry, '__qualname__', '?')}"


class Registry(Generic[T]):
    """Names and aliases to entries (objects, or ``"module:attribute"`` loaded lazily).

    Parameters
    ----------
    kind : str
        What is registered, for messages (``"strategy"``, ``"task"``, ``"terrain"``).
    group : str, optional
        The entry-point group plugins register under.
    adopt : callable, optional
        ``adopt(name, obj)`` is called on each object as it is loaded (or registered as
        an object): it checks it (raising ``TypeError``) and may return a replacement.
    """

    def __init__(self, kind: str, group: str | None = None,
                 adopt: Callable[[str, Any], Any] | None = None) -> None:
        self.kind = kind
        self.group = group
        self._adopt = adopt
        self._entries: dict[str, T | str] = {}
        self._aliases: dict[str, str] = {}
        self._names: dict[str, list[str]] = {}
        self._entry_points_read = group is None

    @staticmethod
    def normalise(name: str) -> str:
        """The one spelling of a name: stripped, lower case, ``_`` as ``-``."""
        return name.strip().lower().replace("_", "-")

    def register(self, name: str, entry: T | str, aliases: tuple[str, ...] = ()) -> str:
        """Registers ``entry`` under ``name`` and ``aliases``; returns the normalised name.

        Registering a name again with the same entry (the object, or text naming it)
        is allowed: the object then replaces its text, and new aliases are added.

        Raises
        ------
        TypeError
            ``name`` is not a non-empty string, or ``aliases`` not a tuple of strings.
        ValueError
            ``name`` or an alias is taken by another entry.
        """
        if not isinstance(name, str) or not name.strip():
            raise TypeError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if isinstance(aliases, str) or not all(isinstance(a, str) for a in aliases):
            raise TypeError(f"{self.kind} {name!r}: aliases must be a tuple of names, "
                            f"got {aliases!r}")
        key = self.normalise(name)
        keys = (key, *(self.normalise(a) for a in aliases))
        for alias in keys:
            owner = self._aliases.get(alias)
            if owner is not None and not self._same(self._entries[owner], entry):
                raise ValueError(f"a {self.kind} named {alias!r} is already registered"
                                 + ("" if owner == alias else f" ({owner!r})"))
        if not isinstance(entry, str) and self._adopt is not None:
            entry = self._adopt(key, entry)
        previous = self._entries.get(key)
        if previous is None or isinstance(previous, str) or not isinstance(entry, str):
            self._entries[key] = entry  # an object loaded stays, not the text naming it
        known = self._names.setdefault(key, [])
        for alias in keys:
            self._aliases[alias] = key
            if alias != key and alias not in known:
                known.append(alias)
        return key

    @staticmethod
    def _same(first: Any, second: Any) -> bool:
        if first is second or first == second:
            return True
        return (isinstance(first, str) or isinstance(second, str)) \
            and entry_point_path(first) == entry_point_path(second)

    def _read_entry_points(self) -> None:
        """Registers the group's entry points not yet known, without importing them."""
        if self._entry_points_read:
            return
        self._entry_points_read = True
        assert self.group is not None
        for ep in entry_points(group=self.group):
            if self.normalise(ep.name) not in self._aliases:
                self.register(ep.name, ep.value)

    def key(self, name: str) -> str:
        """The registered name of ``name`` (a name or an alias).

        Raises
        ------
        TypeError
            ``name`` is not a string.
        ValueError
            Nothing is registered under it; the message lists what is.
        """
        if not isinstance(name, str):
            raise TypeError(f"a {self.kind} name must be a string, got {name!r}")
        normal = self.normalise(name)
        if normal not in self._aliases:
            self._read_entry_points()
        if normal not in self._aliases:
            valid = ", ".join(f"{n} ({', '.join(a)})" if a else n
                              for n, a in sorted(self.names().items()))
            plural = "strategies" if self.kind == "strategy" else f"{self.kind}s"
            raise ValueError(f"unknown {self.kind} {name!r}; valid {plural}: {valid}")
        return self._aliases[normal]

    def entry(self, name: str) -> T | str:
        """The entry of ``name`` as registered (text until it is loaded)."""
        return self._entries[self.key(name)]

    def load(self, name: str) -> T:
        """The object of ``name``, imported (and adopted) on first use, then kept.

        Raises
        ------
        ValueError
            ``name`` is not registered.
        ImportError
            Its entry point cannot be imported.
        """
        key = self.key(name)
        entry = self._entries[key]
        if isinstance(entry, str):
            loaded = load_entry_point(entry)
            current = self._entries[key]  # importing it may have registered it
            if not isinstance(current, str):
                return current
            if self._adopt is not None:
                loaded = self._adopt(key, loaded)
            obj = cast(T, loaded)  # adopt checked it; a plain registry trusts the entry
            self._entries[key] = obj
            return obj
        return entry

    def aliases(self, name: str) -> tuple[str, ...]:
        """The aliases of ``name``'s registered name (entry points read only if unknown)."""
        return tuple(self._names[self.key(name)])

    def names(self) -> dict[str, list[str]]:
        """Every registered name with its aliases (entry points included, none imported)."""
        self._read_entry_points()
        return {name: list(aliases) for name, aliases in self._names.items()}

    def unregister(self, name: str) -> None:
        """Removes ``name`` and its aliases (for tests and interactive sessions)."""
        key = self.key(name)
        del self._entries[key]
        for alias in [*self._names.pop(key, []), key]:
            self._aliases.pop(alias, None)

    def snapshot(self) -> tuple[Any, ...]:
        """The registry's contents, for :meth:`restore` (tests register and restore)."""
        return (dict(self._entries), dict(self._aliases),
                {k: list(v) for k, v in self._names.items()}, self._entry_points_read)

    def restore(self, snapshot: tuple[Any, ...]) -> None:
        """Puts back the contents a :meth:`snapshot` took."""
        entries, aliases, names, read = snapshot
        self._entries, self._aliases = dict(entries), dict(aliases)
        self._names = {k: list(v) for k, v in names.items()}
        self._entry_points_read = read

    def __getitem__(self, name: str) -> T:
        """``registry[name]`` is :meth:`load`."""
        return self.load(name)

    def __contains__(self, name: object) -> bool:
        """Whether ``name`` is registered (entry points are not read for this)."""
        return isinstance(name, str) and self.normalise(name) in self._aliases

    def __iter__(self) -> Iterator[str]:
        """The registered names (not aliases)."""
        return iter(list(self._entries))

    def __repr__(self) -> str:
        """``Registry('strategy', names=[...])``."""
        return f"Registry({self.kind!r}, names={sorted(self._entries)})"
