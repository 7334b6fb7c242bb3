"""The state of a run between two batches: what a checkpoint holds and resume rebuilds.

:meth:`RunState.to_data` gives it as data only (a :mod:`qdmod.state_encoding` tree: the task
as its config, the strategy as its registered name, parameters and
:meth:`~qdmod.strategies.Strategy.state_dict`), which is what a checkpoint stores;
:meth:`RunState.from_data` rebuilds the task and strategy from it. A task or strategy
that cannot be described so is stored as a pickle only if its class opts in
(``pickled_state = True``), and such a state is rebuilt only with ``trust=True``.
"""

from __future__ import annotations

import dataclasses
import pickle
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from qdmod.checks import is_integer, is_real
from qdmod.state_encoding import StateError, UntrustedStateError
from qdmod.strategies.base import Strategy
from qdmod.task import Task

#: What a state holds in place of an object that opted in to being pickled.
PICKLED = "pickle"


@dataclass
class RunState:
    """Everything an :class:`~qdmod.Optimizer` needs to continue a run bit for bit.

    The Optimizer keeps its run in one of these; :meth:`to_dict` is what a checkpoint
    stores and :meth:`from_dict` checks and rebuilds it, so the run state is written out
    in one place only.

    Attributes
    ----------
    strategy : Strategy
        The strategy with its archive or population and its random generators.
    task : Task
        The problem.
    seed : int
        The run's seed (the root entropy of every generator).
    seed_sequence : numpy.random.SeedSequence
        The root seed sequence.
    next_id : int
        The id the next asked individual gets.
    evaluations : int
        Evaluations told so far.
    batches : int
        Batches told so far.
    metrics : list of dict
        One metrics row per told batch (:data:`qdmod.metrics.METRIC_COLUMNS`).
    initial_genomes : int
        How many genomes the run was seeded with (0: a random initial population).
    budget : int or None
        The total evaluations of the current :meth:`~qdmod.Optimizer.run`.
    elapsed : float
        Seconds since the first ask, when the state was taken.
    callbacks : dict
        The state of the run's own callbacks (the lineage recorder, the checkpointer),
        by their ``state_key``.
    """

    strategy: Strategy
    task: Task
    seed: int
    seed_sequence: np.random.SeedSequence
    next_id: int = 0
    evaluations: int = 0
    batches: int = 0
    metrics: list[dict[str, Any]] = field(default_factory=list)
    initial_genomes: int = 0
    budget: int | None = None
    elapsed: float = 0.0
    callbacks: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The state as a dict of its fields (shallow: the strategy is not copied)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def to_data(self) -> dict[str, Any]:
        """The state as data (a :mod:`qdmod.state_encoding` tree), as a checkpoint stores it.

        Raises
        ------
        qdmod.state_encoding.StateError
            The task is not registered (so its config cannot rebuild it) or the strategy
            implements no ``state_dict``, and its class does not opt in to
            ``pickled_state``; or a state holds something that is not data.
        """
        data = self.to_dict()
        data["task"] = _task_data(self.task)
        data["strategy"] = _strategy_data(self.strategy)
        sequence = self.seed_sequence
        data["seed_sequence"] = {"entropy": sequence.entropy, "spawn_key": sequence.spawn_key,
                                 "pool_size": sequence.pool_size,
                                 "n_children_spawned": sequence.n_children_spawned}
        return data

    @classmethod
    def from_data(cls, data: dict[str, Any], trust: bool = False) -> RunState:
        """Rebuilds the RunState that :meth:`to_data` described, and checks it.

        The task is made from its config, the strategy from its registered name and
        parameters, set up with the task, and given its saved state.

        Parameters
        ----------
        data : dict
            What :meth:`to_data` returned (read back from a checkpoint).
        trust : bool
            Whether to unpickle a task or strategy stored as a pickle (their classes opted
            in to ``pickled_state``). Unpickling can run any code: only for states you
            wrote.

        Raises
        ------
        UntrustedStateError
            The state holds a pickle and ``trust`` is False.
        ValueError
            Naming the first missing, wrongly typed or malformed entry (a
            :class:`~qdmod.state_encoding.StateError` for a part that does not rebuild).
        """
        if not isinstance(data, dict):
            raise ValueError(f"it must be a dict, got {type(data).__name__}")
        for name in ("task", "strategy", "seed_sequence"):
            if name not in data:
                raise ValueError(f"it has no {name!r}")
        state = dict(data)
        state["seed_sequence"] = _seed_sequence(data["seed_sequence"])
        state["task"] = _task_from_data(data["task"], trust)
        state["strategy"] = _strategy_from_data(data["strategy"], state["task"],
                                                state["seed_sequence"], trust)
        return cls.from_dict(state)

    @classmethod
    def from_dict(cls, state: dict[str, Any]) -> RunState:
        """Checks ``state`` (as written by :meth:`to_dict`) and rebuilds the RunState.

        A checkpoint of version 1, from before this class (its lineage and checkpoint
        period at the top level, no batch counter), is read too.

        Raises
        ------
        ValueError
            Naming the first missing or wrongly typed entry.
        """
        if not isinstance(state, dict):
            raise ValueError(f"it must be a dict, got {type(state).__name__}")
        state = _upgraded(state)
        for name in (f.name for f in dataclasses.fields(cls)):
            if name not in state:
                raise ValueError(f"it has no {name!r}")
        for name, types, what in _CHECKS:
            value = state[name]
            if not isinstance(value, types) or isinstance(value, bool | np.bool_):
                raise ValueError(f"its {name!r} must be {what}, got {type(value).__name__}")
        for name in ("seed", "next_id", "evaluations", "batches", "initial_genomes"):
            value = state[name]
            if not is_integer(value) or value < 0:
                raise ValueError(f"its {name!r} must be an int >= 0, got {value!r}")
        budget = state["budget"]
        if budget is not None and (not is_integer(budget) or budget < 1):
            raise ValueError(f"its 'budget' must be a positive int or None, got {budget!r}")
        if not all(isinstance(row, dict) for row in state["metrics"]):
            raise ValueError("its 'metrics' must be a list of dicts")
        if not is_real(state["elapsed"]):
            raise ValueError(f"its 'elapsed' must be a number of seconds, "
                             f"got {state['elapsed']!r}")
        callbacks = state["callbacks"]
        if not isinstance(callbacks, dict) or not all(
                isinstance(k, str) and isinstance(v, dict) for k, v in callbacks.items()):
            raise ValueError("its 'callbacks' must map callback names to dicts")
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in state.items() if k in known})


#: What :meth:`RunState.from_dict` requires: name, accepted types, description.
_CHECKS: tuple[tuple[str, Any, str], ...] = (
    ("strategy", Strategy, "a qdmod Strategy"),
    ("task", Task, "a qdmod Task"),
    ("seed", int, "an int"),
    ("seed_sequence", np.random.SeedSequence, "a numpy SeedSequence"),
    ("next_id", int, "an int"),
    ("evaluations", int, "an int"),
    ("batches", int, "an int"),
    ("metrics", list, "a list of metrics rows"),
)


def _upgraded(state: dict[str, Any]) -> dict[str, Any]:
    """A state in the layout of :meth:`RunState.to_dict`, from the layout before it.

    The layout before it is that of checkpoint version 1.
    """
    if state.get("version") != 1 or "metrics" not in state:
        return state
    state = dict(state)
    if isinstance(state["metrics"], list):
        state["batches"] = len(state["metrics"])
    callbacks: dict[str, dict[str, Any]] = {}
    lineage = state.pop("lineage", None)
    if lineage is not None:
        if not isinstance(lineage, dict):
            raise ValueError(f"its 'lineage' must be a dict or None, "
                             f"got {type(lineage).__name__}")
        callbacks["lineage"] = lineage
    every = state.pop("checkpoint_every", None)
    if every is not None:
        if not is_integer(every) or every < 1:
            raise ValueError(f"its 'checkpoint_every' must be >= 1 or None, got {every!r}")
        callbacks["checkpointer"] = {"every": int(every)}
    state["callbacks"] = callbacks
    state.setdefault("initial_genomes", 0)
    state.setdefault("budget", None)
    state.pop("run_dir", None)
    return state


def checkpoint_problem(strategy: Strategy, task: Task) -> str | None:
    """Why a run of ``strategy`` on ``task`` could not be checkpointed, or None.

    It can be when each of them is data (a registered task; a registered strategy that
    implements ``state_dict``) or opts in to ``pickled_state``. The Optimizer asks before
    a run with checkpoints starts, so the problem shows before any evaluation.
    """
    cls = type(strategy)
    if not cls.pickled_state:
        if not _is_registered_strategy(strategy):
            return (f"the strategy {cls.__name__} is not registered under its name "
                    f"{strategy.name!r}, so a checkpoint cannot rebuild it: register it "
                    "(qdmod.strategies.register_strategy) or set pickled_state = True on "
                    "its class")
        if cls.state_dict is Strategy.state_dict:
            return (f"the strategy {cls.__name__} implements no state_dict(), so a "
                    "checkpoint cannot store it as data: implement state_dict() and "
                    "load_state_dict(), or set pickled_state = True on its class")
    config = task.config()
    if not type(task).pickled_state and not _is_registered_task(task, config):
        return (f"the task {type(task).__name__} is not registered under its name "
                f"{config.get('name')!r}, so a checkpoint cannot rebuild it from its config: "
                "register it (qdmod.tasks.register_task) or set pickled_state = True on its "
                "class")
    return None


def _is_registered_strategy(strategy: Strategy) -> bool:
    """Whether ``strategy``'s name makes its own class (so its state can rebuild it)."""
    from qdmod.strategies.registry import strategy_class

    try:
        return strategy_class(strategy.name) is type(strategy)
    except (TypeError, ValueError, KeyError):
        return False


def _is_registered_task(task: Task, config: dict[str, Any]) -> bool:
    """Whether ``task``'s ``config`` (its name) makes a task of its own class again."""
    from qdmod.tasks.registry import task_spec

    name = config.get("name")
    try:
        factory = task_spec(name).load() if isinstance(name, str) else None
    except (TypeError, ValueError, ImportError):
        return False
    return factory is not None and (not isinstance(factory, type) or type(task) is factory)


def _pickled(obj: Any, what: str) -> dict[str, Any]:
    if not getattr(type(obj), "pickled_state", False):
        raise StateError(what)
    return {PICKLED: np.frombuffer(pickle.dumps(obj, protocol=5), dtype=np.uint8)}


def _unpickled(data: dict[str, Any], kind: str, trust: bool) -> Any:
    if not trust:
        raise UntrustedStateError(
            f"its {kind} is stored as a pickle (its class opted in to pickled_state), and "
            "unpickling can run any code: load it only if you wrote it, with "
            "trust_checkpoint=True (qdmod resume --trust-checkpoint)")
    payload = data[PICKLED]
    if not isinstance(payload, np.ndarray) or payload.dtype != np.uint8:
        raise StateError(f"its pickled {kind} is not a byte array")
    try:
        return pickle.loads(payload.tobytes())
    except Exception as exc:  # whatever the unpickled code raised
        raise StateError(f"its pickled {kind} does not load: {type(exc).__name__}: "
                         f"{exc}") from None


def _task_data(task: Task) -> dict[str, Any]:
    """The task as its config, if its name makes the same class again; else a pickle."""
    config = task.config()
    if _is_registered_task(task, config):
        return {"config": config}
    return _pickled(task, f"the task {type(task).__name__} is not registered under its name "
                          f"{config.get('name')!r}, so a checkpoint cannot rebuild it from "
                          "its config; register it (qdmod.tasks.register_task) or set "
                          "pickled_state = True on its class")


def _task_from_data(data: Any, trust: bool) -> Task:
    from qdmod.tasks.registry import from_config

    if isinstance(data, dict) and PICKLED in data:
        return cast(Task, _unpickled(data, "task", trust))
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise StateError("its 'task' must hold the task's config")
    try:
        return from_config(data["config"])
    except (TypeError, ValueError, ImportError) as exc:
        raise StateError(f"its task config does not make a task: {exc}") from None


def _strategy_data(strategy: Strategy) -> dict[str, Any]:
    """The strategy as its registered name, parameters and state; else a pickle."""
    registered = _is_registered_strategy(strategy)
    if registered:
        try:
            state = strategy.state_dict()
        except NotImplementedError as exc:
            if not type(strategy).pickled_state:
                raise StateError(str(exc)) from None
        else:
            return {"name": strategy.name, "params": strategy.params(), "state": state}
    return _pickled(strategy, f"the strategy {type(strategy).__name__} "
                              + ("implements no state_dict()" if registered else
                                 f"is not registered under its name {strategy.name!r}")
                              + ", so a checkpoint cannot store it as data; implement "
                              "state_dict() and load_state_dict() (and register it), or set "
                              "pickled_state = True on its class")


def _strategy_from_data(data: Any, task: Task, seed: np.random.SeedSequence,
                        trust: bool) -> Strategy:
    from qdmod.strategies.registry import strategy_class

    if isinstance(data, dict) and PICKLED in data:
        return cast(Strategy, _unpickled(data, "strategy", trust))
    if not isinstance(data, dict) or not all(k in data for k in ("name", "params", "state")):
        raise StateError("its 'strategy' must hold a name, params and state")
    if not isinstance(data["params"], dict):
        raise StateError("its strategy params must be a dict")
    try:
        strategy = strategy_class(data["name"])(**data["params"])
        # the Optimizer's strategy seed; load_state_dict then sets every generator
        strategy.setup(task, np.random.SeedSequence(
            seed.entropy, spawn_key=(*seed.spawn_key, 0), pool_size=seed.pool_size))
        strategy.load_state_dict(data["state"])
    except StateError:
        raise
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
        raise StateError(f"its strategy {data['name']!r} does not rebuild from its state: "
                         f"{type(exc).__name__}: {exc}") from None
    return strategy


def _seed_sequence(data: Any) -> np.random.SeedSequence:
    if isinstance(data, np.random.SeedSequence):
        return data
    try:
        sequence = np.random.SeedSequence(data["entropy"], spawn_key=tuple(data["spawn_key"]),
                                          pool_size=data["pool_size"],
                                          n_children_spawned=data["n_children_spawned"])
    except (TypeError, ValueError, KeyError) as exc:
        raise StateError(f"its 'seed_sequence' is malformed: {exc}") from None
    return sequence
