"""The state of a run between two batches: what a checkpoint holds and resume rebuilds."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qdmod.checks import is_integer, is_real
from qdmod.strategies.base import Strategy
from qdmod.task import Task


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
