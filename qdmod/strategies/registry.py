"""Strategy registry: names and aliases to classes, plus the plugin hook.

Register a strategy with the decorator::

    from qdmod.strategies import Strategy, register_strategy

    @register_strategy("my-strategy", aliases=("mine",))
    class MyStrategy(Strategy):
        ...

or, from another package, with an entry point in its ``pyproject.toml``::

    [project.entry-points."qdmod.strategies"]
    my-strategy = "my_package.my_module:MyStrategy"

Entry points are read the first time a name is looked up that is not yet known, and
imported when that strategy is first made. qdmod's own strategies (:data:`BUILTIN`) are
``"module:class"`` entries too, imported when one of their names is first looked up, so
that importing qdmod loads neither pyribs, pymoo nor DEAP. The registry is
:data:`STRATEGIES`, a :class:`qdmod.registry.Registry` as the tasks' and terrains' are.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from qdmod.registry import Registry
from qdmod.strategies.base import Strategy

ENTRY_POINT_GROUP = "qdmod.strategies"

#: qdmod's own strategies: name -> ("module:class", aliases), imported on first use.
BUILTIN: dict[str, tuple[str, tuple[str, ...]]] = {
    "map-elites": ("qdmod.strategies.map_elites:MapElites", ("qdsa", "mapelites", "me")),
    "nsga2": ("qdmod.strategies.nsga2:NSGA2", ("mofd",)),
    "ga": ("qdmod.strategies.ga:GA", ("sofo",)),
}

S = TypeVar("S", bound=type[Strategy])


def _adopt(name: str, cls: Any) -> type[Strategy]:
    """A registered strategy: a Strategy subclass, named as registered."""
    if not (isinstance(cls, type) and issubclass(cls, Strategy)):
        raise TypeError(f"{cls!r} is not a subclass of qdmod.strategies.Strategy")
    cls.name = name
    return cls


#: Every strategy by name and alias (:class:`qdmod.registry.Registry`).
STRATEGIES: Registry[type[Strategy]] = Registry("strategy", ENTRY_POINT_GROUP, _adopt)
for _name, (_entry, _aliases) in BUILTIN.items():
    STRATEGIES.register(_name, _entry, _aliases)


def register_strategy(name: str, aliases: tuple[str, ...] = ()) -> Callable[[S], S]:
    """Class decorator that registers a :class:`Strategy` under ``name`` and ``aliases``."""

    def decorator(cls: S) -> S:
        STRATEGIES.register(name, cls, tuple(aliases))
        return cls

    return decorator


def available_strategies() -> dict[str, list[str]]:
    """Registered names, each with its aliases (qdmod's own ones without importing them)."""
    return STRATEGIES.names()


def strategy_class(name: str) -> type[Strategy]:
    """The class registered under ``name`` or one of its aliases."""
    return STRATEGIES.load(name)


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
