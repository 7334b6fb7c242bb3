"""The paper's robot-task parameters per strategy, in one table.

The table is the robot task's own (:attr:`qdmod.robots.Locomotion.strategy_params`,
which ``qdmod run --task locomotion`` uses); the plan of the paper's runs
(:mod:`qdmod.paper.plan`) reads it here.

The paper gives each strategy its own representation parameters (its table of
experiment parameters): the morphological mutation probability ``p_morph``, the
controller mutation probability ``p_ctrl`` and the controller mutation ``sigma``, the
same on the robot task and on its surrogate. :class:`~qdmod.robots.Locomotion` takes
them as ordinary parameters.
"""

from __future__ import annotations

from typing import Any

from qdmod.robots.strategy_params import STRATEGY_PARAMS
from qdmod.strategies.registry import strategy_class
from qdmod.task import Task
from qdmod.tasks import make, task_spec

#: The tasks a suite can run, by the name their runs record: the robot task and its
#: surrogate (a formula instead of the physics, :mod:`qdmod.robots.surrogate`).
ROBOT_TASK = "locomotion"
SURROGATE_TASK = "surrogate-locomotion"
#: The tasks the paper's parameters are for.
ROBOT_TASKS = (ROBOT_TASK, SURROGATE_TASK)

#: The paper's robot-task parameters per strategy (by registered strategy name): the
#: robot task's own table (:data:`qdmod.robots.strategy_params.STRATEGY_PARAMS`).
PAPER_TASK_PARAMS: dict[str, dict[str, float]] = STRATEGY_PARAMS


def paper_strategy(strategy: str) -> str:
    """The registered name of ``strategy``, which must be one the paper compares.

    ``strategy`` is a name or alias such as ``"qdsa"``.

    Raises
    ------
    ValueError
        ``strategy`` is unknown, or not one of the paper's (the message names them).
    """
    name = strategy_class(strategy).name
    if name not in PAPER_TASK_PARAMS:
        raise ValueError(f"the paper has no parameters for strategy {strategy!r}; "
                         f"it has {sorted(PAPER_TASK_PARAMS)}")
    return name


def paper_task_params(strategy: str, task: str = ROBOT_TASK) -> dict[str, float]:
    """The parameters the paper gives ``strategy`` on ``task``, or ``{}`` when it gives none.

    It gives none for a task other than the robot task and its surrogate, and for a
    strategy the paper does not compare (a plugin).

    Parameters
    ----------
    strategy : str
        A registered strategy name or alias.
    task : str
        A registered task name or alias.

    Raises
    ------
    ValueError
        ``strategy`` or ``task`` is not registered.
    """
    name = strategy_class(strategy).name
    if task_spec(task).name not in ROBOT_TASKS or name not in PAPER_TASK_PARAMS:
        return {}
    return dict(PAPER_TASK_PARAMS[name])


def paper_task(strategy: str, task: str = ROBOT_TASK, **params: Any) -> Task:
    """The robot task (or its surrogate) with the paper's parameters for ``strategy``.

    ``params`` (``terrain``, ``sim_seconds``, ...) go to :func:`qdmod.tasks.make` and
    override the paper's.

    Raises
    ------
    ValueError
        ``strategy`` is not one of the paper's, or ``task`` is not a robot task.
    """
    name = paper_strategy(strategy)
    if task_spec(task).name not in ROBOT_TASKS:
        raise ValueError(f"the paper's parameters are for the tasks {list(ROBOT_TASKS)}, "
                         f"not {task!r}")
    return make(task, **{**PAPER_TASK_PARAMS[name], **params})
