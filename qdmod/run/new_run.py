"""A new run from the Optimizer's arguments: its state and parts, checked and built.

:func:`new_run` checks every argument before it builds anything (a process pool, a
temporary lineage folder, the run folder's lock), so a bad one leaves nothing behind,
and returns what :class:`qdmod.Optimizer` is assembled from.
:func:`fit_initial_population` shrinks a default initial population to a smaller
first budget.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any, cast

import numpy as np

from qdmod.callbacks import Callback
from qdmod.checks import is_integer
from qdmod.evaluation.evaluator import Evaluator
from qdmod.run.arguments import check_arguments, check_callbacks, check_genomes
from qdmod.run.lock import RunLock
from qdmod.run.own_callbacks import own_callbacks
from qdmod.run.state import RunState
from qdmod.strategies.base import Strategy
from qdmod.strategies.registry import make_strategy
from qdmod.task import Task

__all__ = ["fit_initial_population", "fresh_copy", "new_run"]


def fresh_copy(seed: np.random.SeedSequence) -> np.random.SeedSequence:
    """``seed`` as it was before anything spawned from it (a strategy's setup spawns).

    Setting a strategy up again then gives the same streams.
    """
    return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key,
                                  pool_size=seed.pool_size)


def new_run(
    strategy: str | Strategy,
    task: Task | None,
    *,
    seed: int | None,
    workers: int,
    executor: Executor | Any | None,
    strategy_params: dict[str, Any] | None,
    callbacks: Iterable[Callback],
    run_dir: str | Path | None,
    lineage: bool | str | Path,
    lineage_genomes: bool | None,
    checkpoint_every: int | None,
    initial_genomes: Sequence[Any] | np.ndarray | None,
    run_lock: RunLock | None = None,
) -> dict[str, Any]:
    """The state and parts of a new run (the arguments are :class:`qdmod.Optimizer`'s).

    ``run_lock``: the run folder's lock, already held (a run started again in place);
    otherwise it is taken here, after every check. The result holds ``state``,
    ``run_dir``, ``callbacks`` (the run's own among them, in order), ``evaluator``,
    ``run_lock``, ``strategy_seed`` and ``default_init_size``.
    """
    check_arguments(task, seed, workers, strategy_params, run_dir, lineage,
                    lineage_genomes, checkpoint_every, executor)
    assert isinstance(task, Task)
    callbacks = own_callbacks(check_callbacks(callbacks), run_dir, lineage,
                              lineage_genomes, checkpoint_every)
    seeds = None if initial_genomes is None else check_genomes(task, initial_genomes)
    made = make_strategy(strategy, **(strategy_params or {}))
    for callback in callbacks:
        callback.check_run(made, task)
    if seeds is not None:
        made.seed_population(seeds)
    seed_sequence = np.random.SeedSequence(seed)
    state = RunState(
        strategy=made, task=task,
        # A SeedSequence made from an int or None has an int entropy.
        seed=int(cast(int, seed_sequence.entropy)),
        seed_sequence=seed_sequence,
        initial_genomes=0 if seeds is None else len(seeds),
    )
    strategy_seed = seed_sequence.spawn(1)[0]
    made.setup(task, fresh_copy(strategy_seed))
    folder = None if run_dir is None else Path(run_dir)
    if run_lock is None and folder is not None:  # before anything can write into it
        run_lock = RunLock.acquire(folder)
    try:
        evaluator = Evaluator(task, workers=workers, executor=executor)
    except BaseException:
        if run_lock is not None:
            run_lock.release()
        raise
    # A name without an init_size means the strategy's default initial population,
    # which a first run() may shrink to a smaller budget; any other is the user's choice.
    default = isinstance(strategy, str) and "init_size" not in (strategy_params or {})
    return {"state": state, "run_dir": folder, "callbacks": callbacks,
            "evaluator": evaluator, "run_lock": run_lock, "strategy_seed": strategy_seed,
            "default_init_size": default}


def fit_initial_population(state: RunState, budget: int, seed: np.random.SeedSequence,
                           *, default: bool) -> None:
    """Makes a new run's initial population fit a first budget smaller than it.

    A ``default`` initial population (the strategy's own, not chosen) shrinks to the
    budget, with a warning, and the strategy is set up again from ``seed``; a chosen one
    larger than the budget is an error.

    Raises
    ------
    ValueError
        If the initial population was chosen and is larger than ``budget``.
    """
    strategy = state.strategy
    init: Any = getattr(strategy, "init_size", None)
    if not is_integer(init) or init <= budget:
        return
    if not default:
        raise ValueError(f"evaluations={budget} is smaller than {strategy.name}'s initial "
                         f"population (init_size={init}): give at least {init} "
                         f"evaluations or a smaller init_size")
    warnings.warn(f"evaluations={budget} is smaller than {strategy.name}'s default initial "
                  f"population of {init}: the initial population is {budget}",
                  UserWarning, stacklevel=4)
    strategy.fit_initial_population(budget)
    strategy.setup(state.task, seed)
