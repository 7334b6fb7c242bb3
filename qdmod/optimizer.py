"""The Optimizer: ask -> evaluate -> tell, for every strategy on every task."""

from __future__ import annotations

import os
import tempfile
import time
import warnings
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.callbacks import Callback, ProgressBar
from qdmod.checkpoint import CHECKPOINT_NAME, read_checkpoint, write_checkpoint
from qdmod.checks import is_integer
from qdmod.evaluation.evaluator import Evaluator
from qdmod.evaluation.validate import validate_evaluations
from qdmod.individuals import OK, Individuals, object_array
from qdmod.lineage import LineageRecorder, LineageStore
from qdmod.metrics import METRIC_COLUMNS, archive_metrics
from qdmod.result import Result, copy_archive
from qdmod.strategies.base import Strategy
from qdmod.strategies.registry import make_strategy
from qdmod.task import Evaluations, Task


def _genome_batch(task: Task, genomes: Sequence[Any] | np.ndarray) -> np.ndarray:
    """``genomes`` as the ``(n, ...)`` batch array of the task's representation."""
    if isinstance(genomes, np.ndarray):
        return genomes
    if np.dtype(task.representation.solution_dtype) == np.dtype(object):
        return object_array(list(genomes))
    return np.asarray(list(genomes), dtype=task.representation.solution_dtype)


#: What :meth:`Optimizer.resume` needs of a checkpoint: key, accepted types, description.
_STATE_KEYS: tuple[tuple[str, Any, str], ...] = (
    ("strategy", Strategy, "a qdmod Strategy"),
    ("task", Task, "a qdmod Task"),
    ("seed", int, "an int"),
    ("seed_sequence", np.random.SeedSequence, "a numpy SeedSequence"),
    ("next_id", int, "an int"),
    ("evaluations", int, "an int"),
    ("metrics", list, "a list of metrics rows"),
    ("checkpoint_every", int | None, "an int or None"),
    ("lineage", dict | None, "a dict or None"),
    ("elapsed", float | int, "a number of seconds"),
)


def _check_state(state: dict[str, Any]) -> None:
    """Raises ``ValueError`` naming the first missing or wrongly typed checkpoint entry."""
    for key, types, what in _STATE_KEYS:
        if key not in state:
            raise ValueError(f"it has no {key!r}")
        value = state[key]
        if not isinstance(value, types) or isinstance(value, bool):
            raise ValueError(f"its {key!r} must be {what}, got {type(value).__name__}")
    for key in ("seed", "next_id", "evaluations"):
        if state[key] < 0:
            raise ValueError(f"its {key!r} must be >= 0, got {state[key]}")
    if state["checkpoint_every"] is not None and state["checkpoint_every"] < 1:
        raise ValueError(f"its 'checkpoint_every' must be >= 1 or None, "
                         f"got {state['checkpoint_every']}")
    missing = {"path", "genomes", "previous_ids"} - set(state["lineage"] or ())
    if state["lineage"] is not None and missing:
        raise ValueError(f"its 'lineage' lacks {sorted(missing)}")
    budget = state.get("budget")
    if budget is not None and (not is_integer(budget) or budget < 1):
        raise ValueError(f"its 'budget' must be a positive int or None, got {budget!r}")
    if not all(isinstance(row, dict) for row in state["metrics"]):
        raise ValueError("its 'metrics' must be a list of dicts")


def _check_callbacks(callbacks: Any) -> list[Callback]:
    """``callbacks`` as a list, each with the three hooks of :class:`Callback`."""
    if isinstance(callbacks, str | bytes | Callback) or not isinstance(callbacks, Iterable):
        raise TypeError(f"callbacks must be an iterable of qdmod.Callback, got {callbacks!r}")
    out = list(callbacks)
    for callback in out:
        if not all(callable(getattr(callback, hook, None))
                   for hook in ("on_start", "on_batch", "on_end")):
            raise TypeError(f"callbacks must be qdmod.Callback objects (with on_start, "
                            f"on_batch and on_end), got {callback!r}")
    return out


def _check_genomes(task: Task, genomes: Any) -> np.ndarray:
    """``initial_genomes`` as a batch array of the task's representation, or a clear error.

    Only the container is checked (a sequence or array of at least one genome, of the
    representation's shape for real vectors); a broken genome inside it is evaluated
    and recorded as failed like any other.
    """
    sized = hasattr(genomes, "__len__") and hasattr(genomes, "__iter__")
    if isinstance(genomes, str | bytes | dict) or not sized:
        raise TypeError(f"initial_genomes must be a sequence or array of genomes, "
                        f"got {type(genomes).__name__}")
    if len(genomes) == 0:
        raise ValueError("initial_genomes must hold at least one genome, got none")
    try:
        batch = _genome_batch(task, genomes)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"initial_genomes are not genomes of {task!r}: {exc}") from None
    dim = task.representation.solution_dim
    if isinstance(dim, int) and np.dtype(task.representation.solution_dtype) != object \
            and (batch.ndim != 2 or batch.shape[1] != dim):
        raise ValueError(f"initial_genomes must have shape (n, {dim}) for {task!r}, "
                         f"got {batch.shape}")
    return batch


def _fresh_copy(seed: np.random.SeedSequence) -> np.random.SeedSequence:
    """``seed`` as it was before anything spawned from it (a strategy's setup spawns), so
    that setting a strategy up again gives the same streams."""
    return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key,
                                  pool_size=seed.pool_size)


class Optimizer:
    """Runs a strategy on a task: one call, whatever the strategy.

    ::

        opt = qdmod.Optimizer(strategy="map-elites", task=qdmod.tasks.Sphere(dim=100), seed=1)
        result = opt.run(evaluations=50_000)

    Swapping the algorithm is one word: ``strategy="nsga2"`` or ``strategy="ga"`` (or the
    paper's names "qdsa", "mofd", "sofo"), or a configured instance such as
    ``qdmod.strategies.MapElites(batch_size=100)``.

    The Optimizer owns everything but the algorithm: ids (unique, consecutive from 0),
    births (evaluations done when an individual was created), evaluation, failure
    handling, metrics and callbacks. For evaluating elsewhere, use :meth:`ask` and
    :meth:`tell` directly.

    Parameters
    ----------
    strategy : str or Strategy
        A registered name or alias, or a strategy instance.
    task : Task
        The problem.
    seed : int, optional
        Seeds every random generator of the run; None draws fresh entropy (recorded in
        :attr:`config`, so the run can still be repeated).
    workers : int
        1: evaluate in this process; N > 1: a local pool of N processes.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Evaluate on this executor instead, e.g. ``executor=client`` with a Dask client.
    strategy_params : dict, optional
        Constructor parameters when ``strategy`` is a name.
    callbacks : iterable of Callback
        Called at the start, after every batch and at the end of :meth:`run`.
    run_dir : str or Path, optional
        Directory of the run: the lineage store is ``run_dir/lineage.sqlite``.
    lineage : bool or str or Path
        Record every individual and membership event in a
        :class:`~qdmod.lineage.LineageStore` (True, the default; in ``run_dir`` or else
        in a new temporary directory), at the given path, or not at all (False).
    lineage_genomes : bool, optional
        Store every genome in the lineage; None uses the representation's default
        (on for robots, off for cheap real vectors).
    checkpoint_every : int, optional
        Write ``run_dir/checkpoint.pkl`` every this many batches and at the end of
        :meth:`run` (needs ``run_dir``); :meth:`resume` continues from it.
    initial_genomes : sequence or numpy.ndarray, optional
        Start from these genomes instead of random ones (e.g. a finished run's
        population, to continue it on another terrain); see
        :meth:`Strategy.seed_population <qdmod.strategies.Strategy.seed_population>`.
    """

    def __init__(
        self,
        strategy: str | Strategy = "map-elites",
        task: Task | None = None,
        *,
        seed: int | None = None,
        workers: int = 1,
        executor: Executor | Any | None = None,
        strategy_params: dict[str, Any] | None = None,
        callbacks: Iterable[Callback] = (),
        run_dir: str | Path | None = None,
        lineage: bool | str | Path = True,
        lineage_genomes: bool | None = None,
        checkpoint_every: int | None = None,
        initial_genomes: Sequence[Any] | np.ndarray | None = None,
    ) -> None:
        # Every argument is checked before anything is built (a process pool, a
        # temporary lineage directory), so a bad one leaves nothing behind.
        if not isinstance(task, Task):
            raise TypeError(f"task must be a qdmod.Task, got {task!r}")
        if seed is not None and (not is_integer(seed) or seed < 0):
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        if not is_integer(workers) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if strategy_params is not None and not (
                isinstance(strategy_params, dict)
                and all(isinstance(k, str) for k in strategy_params)):
            raise TypeError(f"strategy_params must be a dict of parameter name to value, "
                            f"got {strategy_params!r}")
        callbacks = _check_callbacks(callbacks)
        if run_dir is not None and not isinstance(run_dir, str | os.PathLike):
            raise TypeError(f"run_dir must be a path (str or os.PathLike) or None, "
                            f"got {run_dir!r}")
        if not isinstance(lineage, bool | str | os.PathLike):
            raise TypeError(f"lineage must be a bool or a path, got {lineage!r}")
        if lineage_genomes is not None and not isinstance(lineage_genomes, bool):
            raise TypeError(f"lineage_genomes must be a bool or None, got {lineage_genomes!r}")
        if checkpoint_every is not None:
            if not is_integer(checkpoint_every) or checkpoint_every < 1:
                raise ValueError(f"checkpoint_every must be a positive integer, got "
                                 f"{checkpoint_every!r}")
            if run_dir is None:
                raise ValueError("checkpoint_every needs a run_dir to write checkpoints to")
        seeds = None if initial_genomes is None else _check_genomes(task, initial_genomes)
        self.task = task
        self.strategy = make_strategy(strategy, **(strategy_params or {}))
        # A name without an init_size means the strategy's default initial population,
        # which run() may shrink to a smaller budget; any other is the user's choice.
        self._default_init_size = (isinstance(strategy, str)
                                   and "init_size" not in (strategy_params or {}))
        #: How many genomes the run was seeded with (0: a random initial population).
        self.initial_genomes = 0 if seeds is None else len(seeds)
        if seeds is not None:
            self.strategy.seed_population(seeds)
        self._seed_sequence = np.random.SeedSequence(seed)
        self.seed = int(self._seed_sequence.entropy)  # type: ignore[arg-type]
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.checkpoint_every = None if checkpoint_every is None else int(checkpoint_every)
        #: The total evaluations of the current :meth:`run` (recorded in checkpoints).
        self.budget: int | None = None
        self.callbacks = callbacks
        self._strategy_seed = self._seed_sequence.spawn(1)[0]
        self.strategy.setup(task, _fresh_copy(self._strategy_seed))
        self._evaluator = Evaluator(task, workers=workers, executor=executor)
        self.lineage = self._lineage_recorder(lineage, lineage_genomes)
        self._next_id = 0
        self.evaluations = 0
        self._pending: Individuals | None = None
        self._metrics: list[dict[str, Any]] = []
        self._started = 0.0  # wall clock of the first ask()

    def _lineage_recorder(
        self, lineage: bool | str | Path, genomes: bool | None
    ) -> LineageRecorder | None:
        if lineage is False:
            return None
        if lineage is True:
            directory = self.run_dir or Path(tempfile.mkdtemp(prefix="qdmod-run-"))
            path = directory / "lineage.sqlite"
        elif isinstance(lineage, str | Path):
            path = Path(lineage)
        else:
            raise TypeError(f"lineage must be a bool or a path, got {lineage!r}")
        return LineageRecorder(path, genomes=genomes)

    @property
    def lineage_store(self) -> LineageStore | None:
        """The run's lineage store (None before the first batch or with lineage off)."""
        return None if self.lineage is None else self.lineage.store

    @property
    def config(self) -> dict[str, Any]:
        """The run's configuration, JSON-serialisable."""
        return {
            "strategy": self.strategy.name,
            "strategy_params": self.strategy.params(),
            "task": self.task.config(),
            "representation": self.task.representation.config(),
            "seed": self.seed,
            "initial_genomes": self.initial_genomes,
            "workers": self._evaluator.workers,
            "backend": self._evaluator.backend,
            "versions": {
                pkg: version(pkg)
                for pkg in ("qdmod", "ribs", "pymoo", "deap", "numpy", "pandas", "pybullet")
            },
        }

    def ask(self) -> Individuals:
        """The next batch to evaluate, with ids and births assigned.

        Raises ``RuntimeError`` if the previous batch has not been told yet.
        """
        if self._pending is not None:
            raise RuntimeError("ask() called twice: tell() the pending batch first")
        if self._next_id == 0:
            self._started = time.perf_counter()
        batch = self.strategy.ask()
        n = len(batch)
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        births = np.full(n, self.evaluations, dtype=np.int64)
        self._next_id += n
        self._pending = batch.with_(ids=ids, births=births)
        return self._pending

    def tell(
        self,
        fitness: np.ndarray,
        descriptors: np.ndarray,
        status: np.ndarray | None = None,
        errors: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """Gives the evaluation of the pending batch, row for row; returns its metrics.

        Non-finite fitness or descriptors mark a row failed (it never enters an
        archive). ``status`` may mark rows "failed" or "unstable" explicitly.
        """
        if self._pending is None:
            raise RuntimeError("tell() called without a pending batch: ask() first")
        checked = validate_evaluations(
            Evaluations(fitness, descriptors, status, errors),
            len(self._pending),
            self.task.descriptor_space.dim,
        )
        return self._tell(checked)

    def _tell(self, checked: Evaluations) -> dict[str, Any]:
        """Tells the pending batch its evaluation, already checked by validate_evaluations."""
        batch = self._pending
        assert batch is not None
        batch = batch.with_(
            fitness=checked.fitness,
            descriptors=checked.descriptors,
            status=checked.status,
            errors=checked.errors,
        )
        self.strategy.tell(batch)
        self._pending = None
        self.evaluations += len(batch)
        row = self._record(batch)
        if self.lineage is not None:
            self.lineage.on_batch(self, batch, row)
        if self.checkpoint_every and len(self._metrics) % self.checkpoint_every == 0:
            self.checkpoint()
        for callback in self.callbacks:
            callback.on_batch(self, batch, row)
        return row

    def _record(self, batch: Individuals) -> dict[str, Any]:
        ok = batch.ok
        row: dict[str, Any] = {
            "batch": len(self._metrics),
            "evaluations": self.evaluations,
            **archive_metrics(self.strategy.archive, self.task.descriptor_space),
            "batch_size": len(batch),
            "batch_failed": int(len(batch) - ok.sum()),
            "batch_best_fitness": float(batch.fitness[ok].max()) if ok.any() else np.nan,
            "elapsed_s": time.perf_counter() - self._started,
        }
        self._metrics.append(row)
        return row

    def step(self) -> dict[str, Any]:
        """Asks, evaluates and tells one batch; returns its metrics row."""
        batch = self.ask()
        return self._tell(self._evaluator.evaluate(batch.genomes))

    def run(self, evaluations: int, *, progress: bool = False) -> Result:
        """Runs batches until at least ``evaluations`` evaluations are done in total.

        Batches are never cut, so the run can end up to one batch past the budget.
        Calling ``run`` again continues the same run up to the new total.

        A first budget smaller than the strategy's initial population is an error when the
        initial population was chosen (``init_size`` given, or a strategy instance);
        otherwise the default initial population shrinks to the budget, with a warning.
        """
        if not isinstance(evaluations, int | np.integer) or evaluations < 1:
            raise ValueError(f"evaluations must be a positive integer, got {evaluations!r}")
        self._fit_initial_population(int(evaluations))
        self.budget = int(evaluations)
        callbacks = list(self.callbacks)
        if progress:
            callbacks.append(ProgressBar(total=int(evaluations)))
        saved, self.callbacks = self.callbacks, callbacks
        try:
            for callback in callbacks:
                callback.on_start(self)
            while self.evaluations < evaluations:
                self.step()
            if self.checkpoint_every:
                self.checkpoint()
            result = self.result()
            for callback in callbacks:
                callback.on_end(self, result)
        finally:
            self.callbacks = saved
        return result

    def _fit_initial_population(self, budget: int) -> None:
        """Makes the initial population fit a first budget smaller than it (see
        :meth:`run`)."""
        init = getattr(self.strategy, "init_size", None)
        if self.evaluations or self._pending is not None or not is_integer(init) \
                or init <= budget:
            return
        name = self.strategy.name
        if not self._default_init_size:
            raise ValueError(f"evaluations={budget} is smaller than {name}'s initial "
                             f"population (init_size={init}): give at least {init} "
                             f"evaluations or a smaller init_size")
        warnings.warn(f"evaluations={budget} is smaller than {name}'s default initial "
                      f"population of {init}: the initial population is {budget}",
                      UserWarning, stacklevel=3)
        self.strategy.init_size = budget
        if getattr(self.strategy, "elitism", 0) > budget:
            self.strategy.elitism = budget
        self.strategy.setup(self.task, _fresh_copy(self._strategy_seed))

    def checkpoint(self, path: str | Path | None = None) -> Path:
        """Writes a checkpoint (default ``run_dir/checkpoint.pkl``) between two batches."""
        if self._pending is not None:
            raise RuntimeError("cannot checkpoint with a batch asked but not told")
        if path is None:
            if self.run_dir is None:
                raise ValueError("checkpoint() needs a path or the Optimizer's run_dir")
            path = self.run_dir / CHECKPOINT_NAME
        state = {
            "strategy": self.strategy,
            "task": self.task,
            "seed": self.seed,
            "seed_sequence": self._seed_sequence,
            "next_id": self._next_id,
            "evaluations": self.evaluations,
            "metrics": self._metrics,
            "run_dir": None if self.run_dir is None else str(self.run_dir),
            "checkpoint_every": self.checkpoint_every,
            "initial_genomes": self.initial_genomes,
            "budget": self.budget,
            "lineage": None if self.lineage is None else self.lineage.state(),
            "elapsed": time.perf_counter() - self._started if self._next_id else 0.0,
        }
        return write_checkpoint(path, state)

    @classmethod
    def resume(
        cls,
        run_dir: str | Path,
        *,
        workers: int = 1,
        executor: Executor | Any | None = None,
        callbacks: Iterable[Callback] = (),
    ) -> Optimizer:
        """Continues the run whose checkpoint is in ``run_dir``.

        Batches recorded in the lineage after the checkpoint (by a run that crashed)
        are dropped and redone, so the resumed run ends exactly as an uninterrupted
        run with the same seed would: same archive, same fitness values, same lineage.
        Evaluation backend and callbacks are chosen anew.

        Raises
        ------
        qdmod.checkpoint.CheckpointError
            If there is no checkpoint, or it (and the previous one) is corrupt, not a
            qdmod checkpoint, or lacks an entry or has one of the wrong type; the
            message names the file. Nothing in ``run_dir`` is changed then.
        TypeError, ValueError
            For a ``run_dir``, ``workers`` or ``callbacks`` of the wrong type or value.
        """
        if not isinstance(run_dir, str | os.PathLike):
            raise TypeError(f"run_dir must be a path (str or os.PathLike), got {run_dir!r}")
        if not is_integer(workers) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        callbacks = _check_callbacks(callbacks)
        state = read_checkpoint(run_dir, check=_check_state)
        opt = cls.__new__(cls)
        opt.task = state["task"]
        opt.strategy = state["strategy"]
        opt.seed = state["seed"]
        opt._seed_sequence = state["seed_sequence"]
        opt.run_dir = Path(run_dir)
        opt.checkpoint_every = state["checkpoint_every"]
        opt.initial_genomes = state.get("initial_genomes", 0)
        opt.budget = state.get("budget")
        opt._next_id = state["next_id"]
        opt.evaluations = state["evaluations"]
        opt._metrics = list(state["metrics"])
        opt._pending = None
        opt._default_init_size = False    # a resumed run has its initial population
        opt._strategy_seed = None
        opt._started = time.perf_counter() - state["elapsed"]
        opt.callbacks = list(callbacks)
        opt.lineage = (None if state["lineage"] is None
                       else LineageRecorder.resume(state["lineage"], len(opt._metrics)))
        opt._evaluator = Evaluator(opt.task, workers=workers, executor=executor)
        return opt

    @property
    def metrics(self) -> pd.DataFrame:
        """One row per told batch (columns :data:`qdmod.metrics.METRIC_COLUMNS`)."""
        return pd.DataFrame(self._metrics, columns=list(METRIC_COLUMNS))

    def population(self) -> pd.DataFrame:
        """The strategy's current population as a DataFrame."""
        frame = self.strategy.population().to_frame(list(self.task.descriptor_space.names))
        for name, values in self.strategy.population_extras().items():
            frame[name] = values
        return frame

    def result(self) -> Result:
        """The run so far: archive, metrics, population and configuration.

        The result holds a copy of the strategy's archive, so it does not change when
        the run goes on.
        """
        config = self.config
        config["evaluations"] = self.evaluations
        return Result(
            archive=copy_archive(self.strategy.archive),
            metrics=self.metrics,
            population=self.population(),
            config=config,
            lineage=self.lineage_store,
            representation=self.task.representation,
        )

    def close(self) -> None:
        """Releases the evaluation backend and closes the lineage store."""
        self._evaluator.close()
        if self.lineage is not None:
            self.lineage.close()

    def __enter__(self) -> Optimizer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"Optimizer(strategy={self.strategy!r}, task={self.task!r}, seed={self.seed}, "
            f"evaluations={self.evaluations})"
        )


__all__ = ["OK", "Optimizer"]
