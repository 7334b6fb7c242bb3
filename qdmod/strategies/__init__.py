"""Strategies: MAP-Elites, NSGA-II and a generational GA, plus the plugin registry."""

from qdmod.strategies.base import Strategy
from qdmod.strategies.ga import GA
from qdmod.strategies.map_elites import MapElites
from qdmod.strategies.nsga2 import NSGA2
from qdmod.strategies.population_strategy import PopulationStrategy
from qdmod.strategies.registry import (
    available_strategies,
    make_strategy,
    register_strategy,
    strategy_class,
)

__all__ = [
    "GA",
    "NSGA2",
    "MapElites",
    "PopulationStrategy",
    "Strategy",
    "available_strategies",
    "make_strategy",
    "register_strategy",
    "strategy_class",
]
