"""Strategies: MAP-Elites, NSGA-II and a generational GA, plus the plugin registry.

The strategies and the :class:`CuriosityEmitter` are imported on first use (``from
qdmod.strategies import MapElites`` or ``qdmod.strategies.MapElites``), so that
``import qdmod`` loads neither pyribs, pymoo nor DEAP.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from qdmod.strategies.base import Strategy
from qdmod.strategies.registry import (
    available_strategies,
    make_strategy,
    register_strategy,
    strategy_class,
)

if TYPE_CHECKING:
    from qdmod.strategies.curiosity_emitter import CuriosityEmitter, GaussianNoise
    from qdmod.strategies.ga import GA
    from qdmod.strategies.map_elites import MapElites
    from qdmod.strategies.nsga2 import NSGA2
    from qdmod.strategies.population_strategy import PopulationStrategy

#: The names imported on first use, and their modules.
_LAZY = {
    "CuriosityEmitter": "qdmod.strategies.curiosity_emitter",
    "GaussianNoise": "qdmod.strategies.curiosity_emitter",
    "GA": "qdmod.strategies.ga",
    "MapElites": "qdmod.strategies.map_elites",
    "NSGA2": "qdmod.strategies.nsga2",
    "PopulationStrategy": "qdmod.strategies.population_strategy",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'qdmod.strategies' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "GA",
    "NSGA2",
    "CuriosityEmitter",
    "GaussianNoise",
    "MapElites",
    "PopulationStrategy",
    "Strategy",
    "available_strategies",
    "make_strategy",
    "register_strategy",
    "strategy_class",
]
