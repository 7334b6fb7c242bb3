"""Strategy registry: names and aliases to classes, plus the plugin hook.

Register a strategy with the decorator::

    from qdmod.strategies import Strategy, register_strategy

    @register_strategy("my-strategy", aliases=("mine",))
    class MyStrategy(Strategy):
        ...

or, from another package, with an entry point in its ``pyproject.toml``::

    [project.entry-points."qdmod.strategies"]
    my-strategy = "my_package.my_module:MyStrategy"

Entry points are loaded the first time a name is looked up that is not yet known.
qdmod's own strategies (:data:`BUILTIN`) are imported when one of their names is first
looked up, so that importing qdmod loads neither pyribs, pymoo nor DEAP.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from importlib.metadata import entry_points
from typing import Any, TypeVar

from qdmod.strategies.base import Strategy

ENTRY_POINT_GROUP = "qdmod.strategies"

#: qdmod's own strategies: name -> (module that registers it on import, aliases).
BUILTIN: dict[str, tuple[str, tuple[str, ...]]] = {
    "map-elites": ("qdmod.strategies.map_elites", ("qdsa", "mapelites", "me")),
    "nsga2": ("qdmod.strategies.nsga2", ("mofd",)),
    "ga": ("qdmod.strategies.ga", ("sofo",)),
}
_BUILTIN_ALIASES = {alias: name for name, (_, aliases) in BUILTIN.items()
                    for alias in (name, *aliases)}

_CLASSES: dict[str, type[Strategy]] = {}
_ALIASES: dict[str, str] = {}
_entry_points_loaded = False

S = TypeVar("S", bound=type[Strategy])


def _normalise(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def register_strategy(name: str, aliases: tuple[str, ...] = ()) -> Callable[[S], S]:
    """Class decorator that registers a :class:`Strategy` under ``name`` and ``aliases``."""

    def decorator(cls: S) -> S:
        if not (isinstance(cls, type) and issubclass(cls, Strategy)):
            raise TypeError(f"{cls!r} is not a subclass of qdmod.strategies.Strategy")
        key = _normalise(name)
        if key in _ALIASES and _CLASSES[_ALIASES[key]] is not cls:
            raise ValueError(f"a strategy named {name!r} is already registered")
        cls.name = key
        _CLASSES[key] = cls
        _ALIASES[key] = key
        for alias in aliases:
            _ALIASES[_normalise(alias)] = key
        return cls

    return decorator


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        cls = ep.load()
        if _normalise(ep.name) not in _ALIASES:
            register_strategy(ep.name)(cls)


def _load_builtin(key: str) -> None:
    """Imports the module of qdmod's own strategy named ``key`` (an alias too), if any."""
    name = _BUILTIN_ALIASES.get(key)
    if name is not None and name not in _CLASSES:
        import_module(BUILTIN[name][0])  # its @register_strategy registers it


def available_strategies() -> dict[str, list[str]]:
    """Registered names, each with its aliases (qdmod's own ones without importing them)."""
    _load_entry_points()
    out: dict[str, list[str]] = {name: list(aliases) for name, (_, aliases) in BUILTIN.items()}
    for name in _CLASSES:
        out.setdefault(name, [])
    for alias, name in _ALIASES.items():
        if alias != name and alias not in out[name]:
            out[name].append(alias)
    return out


def strategy_class(name: str) -> type[Strategy]:
    """The class registered under ``name`` or one of its aliases."""
    key = _normalise(name)
    if key not in _ALIASES:
        _load_builtin(key)
    if key not in _ALIASES:
        _load_entry_points()
    if key not in _ALIASES:
        valid = ", ".join(
            f"{n} ({', '.join(a)})" if a else n for n, a in available_strategies().items()
        )
        raise ValueError(f"unknown strategy {name!r}; valid strategies: {valid}")
    return _CLASSES[_ALIASES[key]]


def make_strategy(spec: str | Strategy, **params: Any) -> Strategy:
    """A strategy from a registered name (with constructor ``params``) or an instance."""
    if isinstance(spec, Strategy):
        if params:
            raise ValueError(
                "strategy parameters go to the strategy's constructor when an instance "
                f"is given; got extra parameters {sorted(params)}"
            )
        return spec
    if not isinstance(spec, str):
        raise TypeError(f"strategy must be a name or a Strategy instance, got {spec!r}")
    return strategy_class(spec)(**params)
