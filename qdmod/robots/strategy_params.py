"""The robot task's representation parameters per strategy, as the benchmark's study sets them.

The study the benchmark reproduces (Nordmoen et al.) gives each strategy its own
morphological mutation probability ``p_morph``, controller mutation probability
``p_ctrl`` and controller mutation ``sigma``, on the robot task and on its surrogate.
:class:`~qdmod.robots.Locomotion` declares them as its
:attr:`~qdmod.Task.strategy_params`, so ``qdmod run --task locomotion --strategy ga``
makes the task with the GA's; they remain ordinary constructor parameters, and
:mod:`qdmod.paper` reads the same table for its suite.
"""

from __future__ import annotations

#: The robot task's parameters per strategy (by registered strategy name).
STRATEGY_PARAMS: dict[str, dict[str, float]] = {
    "map-elites": {"p_morph": 0.4, "p_ctrl": 1.0, "sigma": 0.005},
    "nsga2": {"p_morph": 0.2, "p_ctrl": 1.0, "sigma": 0.01},
    "ga": {"p_morph": 0.2, "p_ctrl": 1.0, "sigma": 0.01},
}
