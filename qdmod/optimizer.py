"""The Optimizer: ask -> evaluate -> tell, for every strategy on every task."""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from qdmod.callbacks import Callback, ProgressBar
from qdmod.errors import CallOrderError
from qdmod.evaluation.evaluator import Evaluator
from qdmod.evaluation.validate import validate_evaluations
from qdmod.individuals import OK, Individuals
from qdmod.metrics import METRIC_COLUMNS, archive_metrics
from qdmod.run.arguments import (
    check_evaluations,
)
from qdmod.run.checkpoint_format import CHECKPOINT_NAME, write_checkpoint
from qdmod.run.lock import RunLock
from qdmod.run.manifest import save_files
from qdmod.run.new_run import fit_initial_population, fresh_copy, new_run
from qdmod.run.own_callbacks import ABSENT
from qdmod.run.result import CONFIG_NAME, Result, copy_archive, write_config
from qdmod.run.state import RunState
from qdmod.strategies.base import Strategy
from qdmod.task import Evaluations, Task
from qdmod.versions import package_versions

if TYPE_CHECKING:
    import pandas as pd

    from qdmod.lineage import LineageRecorder, LineageStore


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
        Directory of the run (made if missing, and removed again by :meth:`close` if
        nothing was written to it): the lineage store is
        ``run_dir/lineage.sqlite``. The Optimizer holds the folder's lock
        (``run_dir/run.lock``, see :mod:`qdmod.run.lock`) from its creation until
        :meth:`close`: one writer per run folder.
    lineage : bool or str or Path
        Record every individual and membership event in a
        :class:`~qdmod.lineage.LineageStore` (True, the default; in ``run_dir`` or else
        in a new temporary directory), at the given path, or not at all (False).
    lineage_genomes : bool, optional
        Store every genome in the lineage; None uses the representation's default
        (on for robots, off for cheap real vectors).
    checkpoint_every : int, optional
        Write ``run_dir/checkpoint.npz`` every this many batches and at the end of
        :meth:`run` (needs ``run_dir``); :meth:`resume` continues from it.
    initial_genomes : sequence or numpy.ndarray, optional
        Start from these genomes instead of random ones (e.g. a finished run's
        population, to continue it on another terrain); see
        :meth:`Strategy.seed_population <qdmod.strategies.Strategy.seed_population>`.

    Raises
    ------
    qdmod.run.lock.RunLockedError
        If another Optimizer, in this process or another, holds ``run_dir`` (the
        message names it: pid, host, since when).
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
        self._assemble(**new_run(
            strategy, task, seed=seed, workers=workers, executor=executor,
            strategy_params=strategy_params, callbacks=callbacks, run_dir=run_dir,
            lineage=lineage, lineage_genomes=lineage_genomes,
            checkpoint_every=checkpoint_every, initial_genomes=initial_genomes))

    @classmethod
    def _built(cls, run_lock: RunLock, **arguments: Any) -> Optimizer:
        """A new Optimizer of ``arguments`` (those of ``__init__``), folder lock held.

        ``run_lock`` is the run folder's lock, taken already (a run started again in
        place keeps the lock its resume took).
        """
        return cls._assembled(**new_run(**arguments, run_lock=run_lock))

    @classmethod
    def _assembled(cls, **parts: Any) -> Optimizer:
        """An Optimizer of a run's state and parts (see :meth:`_assemble`)."""
        opt = cls.__new__(cls)
        opt._assemble(**parts)
        return opt

    def _assemble(self, state: RunState, *, run_dir: Path | None,
                  callbacks: list[Callback], evaluator: Evaluator,
                  run_lock: RunLock | None, started: float = 0.0,
                  strategy_seed: np.random.SeedSequence | None = None,
                  default_init_size: bool = False) -> None:
        """Every attribute of an Optimizer, set in this one place.

        ``strategy_seed`` and ``default_init_size`` are those of a new run (its strategy
        can still be set up again for a smaller first budget); a resumed run has
        neither. ``started``: the wall clock of the run's first ask (0 before it).
        """
        self.state = state
        self.run_dir = run_dir
        self.callbacks = callbacks
        self._evaluator = evaluator
        self._run_lock = run_lock
        self._strategy_seed = strategy_seed
        self._default_init_size = default_init_size
        self._pending: Individuals | None = None
        self._started = started

    # -- the run's state -----------------------------------------------------------

    @property
    def strategy(self) -> Strategy:
        """The strategy (with its archive or population)."""
        return self.state.strategy

    @property
    def task(self) -> Task:
        """The problem."""
        return self.state.task

    @property
    def seed(self) -> int:
        """The run's seed (drawn from fresh entropy when none was given)."""
        return self.state.seed

    @property
    def evaluations(self) -> int:
        """Evaluations told so far."""
        return self.state.evaluations

    @property
    def batches(self) -> int:
        """Batches told so far."""
        return self.state.batches

    @property
    def initial_genomes(self) -> int:
        """How many genomes the run was seeded with (0: a random initial population)."""
        return self.state.initial_genomes

    @property
    def budget(self) -> int | None:
        """The total evaluations of the current :meth:`run` (recorded in checkpoints)."""
        return self.state.budget

    @budget.setter
    def budget(self, value: int | None) -> None:
        self.state.budget = value

    @property
    def lineage(self) -> LineageRecorder | None:
        """The run's lineage recorder (None with lineage off)."""
        found = next((c for c in self.callbacks if c.state_key == "lineage"), None)
        return cast("LineageRecorder | None", found)

    @property
    def checkpoint_every(self) -> int | None:
        """Batches between two checkpoints (None: no checkpoints)."""
        return cast("int | None", self._callback_config()["checkpoint_every"])

    def _callback_config(self) -> dict[str, Any]:
        """The config entries the run's own callbacks decide (:data:`ABSENT` filled in)."""
        entries = dict(ABSENT)
        for callback in self.callbacks:
            entries.update(callback.config(self))
        return entries

    @property
    def lineage_store(self) -> LineageStore | None:
        """The run's lineage store (None before the first batch or with lineage off)."""
        return None if self.lineage is None else self.lineage.store

    @property
    def config(self) -> dict[str, Any]:
        """The run's configuration, JSON-serialisable.

        Besides the strategy, task, seed and evaluation backend it holds what a run
        stopped before its first checkpoint needs to start again in place
        (:meth:`resume`): ``budget``, ``checkpoint_every`` and ``lineage`` (None when
        off, else its ``path``, relative to ``run_dir`` when inside it or None for the
        default, and ``genomes``).
        """
        return {
            "strategy": self.strategy.name,
            "strategy_params": self.strategy.params(),
            "task": self.task.config(),
            "representation": self.task.representation.config(),
            "seed": self.seed,
            "initial_genomes": self.initial_genomes,
            "workers": self._evaluator.workers,
            "backend": self._evaluator.backend,
            "budget": self.budget,
            **self._callback_config(),
            "versions": package_versions(),
        }

    # -- ask, tell, run ------------------------------------------------------------

    def ask(self) -> Individuals:
        """The next batch to evaluate, with ids and births assigned.

        Raises ``RuntimeError`` if the previous batch has not been told yet.
        """
        if self._pending is not None:
            raise CallOrderError("ask() called twice: tell() the pending batch first")
        state = self.state
        if state.next_id == 0:
            self._started = time.perf_counter()
        batch = state.strategy.ask()
        n = len(batch)
        ids = np.arange(state.next_id, state.next_id + n, dtype=np.int64)
        births = np.full(n, state.evaluations, dtype=np.int64)
        state.next_id += n
        self._pending = batch.with_(ids=ids, births=births)
        return self._pending

    def tell(
        self,
        fitness: np.ndarray,
        descriptors: np.ndarray,
        status: np.ndarray | None = None,
        errors: np.ndarray | None = None,
        info: dict[str, np.ndarray] | None = None,
    ) -> dict[str, Any]:
        """Gives the evaluation of the pending batch, row for row; returns its metrics.

        Non-finite fitness or descriptors mark a row failed (it never enters an
        archive). ``status`` may mark rows "failed" or "unstable" explicitly. ``info``
        holds named numeric columns of per-evaluation information, ``(n,)`` or
        ``(n, k)`` each (:attr:`qdmod.task.Evaluations.info`), which the lineage keeps.
        """
        if self._pending is None:
            raise CallOrderError("tell() called without a pending batch: ask() first")
        checked = validate_evaluations(
            Evaluations(fitness, descriptors, status, errors, info),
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
        self.strategy.tell(batch)  # without the info: strategies have no use for it
        if checked.info is not None:
            batch = batch.with_(info=checked.info)
        self._pending = None
        self.state.evaluations += len(batch)
        row = self._record(batch)
        self.state.batches += 1
        for callback in self.callbacks:
            callback.on_batch(self, batch, row)
        return row

    def _record(self, batch: Individuals) -> dict[str, Any]:
        ok = batch.ok
        fitness = batch.fitness
        assert fitness is not None  # _tell has just filled it in
        row: dict[str, Any] = {
            "batch": self.state.batches,
            "evaluations": self.state.evaluations,
            **archive_metrics(self.strategy.archive, self.task.descriptor_space),
            "batch_size": len(batch),
            "batch_failed": int(len(batch) - ok.sum()),
            "batch_best_fitness": float(fitness[ok].max()) if ok.any() else np.nan,
            "elapsed_s": time.perf_counter() - self._started,
        }
        self.state.metrics.append(row)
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
        evaluations = check_evaluations(evaluations)
        self._fit_initial_population(evaluations)
        self.state.budget = evaluations
        callbacks = list(self.callbacks)
        if progress:
            callbacks.append(ProgressBar(total=evaluations))
        saved, self.callbacks = self.callbacks, callbacks
        try:
            for callback in callbacks:
                callback.on_start(self)
            if self.run_dir is not None and self.evaluations == 0 and self._pending is None:
                self._write_config()
            while self.evaluations < evaluations:
                self.step()
            result = self.result()
            for callback in callbacks:
                callback.on_end(self, result)
        finally:
            self.callbacks = saved
        return result

    def _write_config(self) -> None:
        """Writes ``run_dir/config.json`` (and the manifest) as the run starts.

        A run killed before its first checkpoint can then start again in place
        (:meth:`resume`).
        """
        assert self.run_dir is not None
        config = {**self.config, "evaluations": self.evaluations}
        self.run_dir.mkdir(parents=True, exist_ok=True)
        save_files(self.run_dir, {CONFIG_NAME: lambda path: write_config(path, config)})

    def _fit_initial_population(self, budget: int) -> None:
        """Makes the initial population fit a first budget smaller than it.

        See :meth:`run`.
        """
        if not self.evaluations and self._pending is None and self._strategy_seed is not None:
            fit_initial_population(self.state, budget, fresh_copy(self._strategy_seed),
                                   default=self._default_init_size)

    # -- checkpoints ---------------------------------------------------------------

    def checkpoint(self, path: str | Path | None = None) -> Path:
        """Writes a checkpoint (default ``run_dir/checkpoint.npz``) between two batches."""
        if self._pending is not None:
            raise CallOrderError("cannot checkpoint with a batch asked but not told")
        if path is None:
            if self.run_dir is None:
                raise ValueError("checkpoint() needs a path or the Optimizer's run_dir")
            path = self.run_dir / CHECKPOINT_NAME
        state = self.state
        state.elapsed = time.perf_counter() - self._started if state.next_id else 0.0
        state.callbacks = {callback.state_key: callback.state(self.run_dir)
                           for callback in self.callbacks if callback.state_key is not None}
        return write_checkpoint(path, state.to_data())

    @classmethod
    def resume(
        cls,
        run_dir: str | Path,
        *,
        workers: int = 1,
        executor: Executor | Any | None = None,
        callbacks: Iterable[Callback] = (),
        trust_checkpoint: bool = False,
    ) -> Optimizer:
        """Continues the run whose checkpoint is in ``run_dir``.

        The checkpoint is data only and reading it runs no code. One that holds a pickle
        (a qdmod 0.1 checkpoint, or a third-party strategy or task that opted in to
        ``pickled_state``) is loaded only with ``trust_checkpoint=True``: unpickling can
        run any code, so pass it only for run folders you wrote.

        Batches recorded in the lineage after the checkpoint (by a run that crashed)
        are dropped and redone, so the resumed run ends exactly as an uninterrupted
        run with the same seed would: same archive, same fitness values, same lineage.
        Evaluation backend and callbacks are chosen anew; the run's lineage recorder
        and checkpointer are rebuilt from the checkpoint.

        The resumed Optimizer holds the folder's lock (``run_dir/run.lock``) until
        :meth:`close`, as a new one does.

        The lineage store must hold the batches the checkpoint counts, intact: a store
        that was deleted, replaced or changed is an error naming it (and the batch),
        not a run that silently goes on with part of its lineage. ``config.json`` is
        checked against the folder's manifest (:mod:`qdmod.run.manifest`).

        A run stopped before its first checkpoint (``run_dir`` holds its
        ``config.json``, and maybe part of its lineage, but no checkpoint) starts again
        from the beginning, as its ``config.json`` describes it, with a warning saying so;
        the partial lineage store is replaced. It then ends as the uninterrupted run
        would have.

        Raises
        ------
        qdmod.run.lock.RunLockedError
            If another Optimizer (a run still going, another resume) holds ``run_dir``;
            the message names it. Nothing in ``run_dir`` is changed then.
        qdmod.run.checkpoint_format.UntrustedCheckpointError
            If the checkpoint holds a pickle and ``trust_checkpoint`` is False.
        qdmod.run.checkpoint_format.CheckpointError
            If there is no checkpoint (nor a ``config.json`` to start again from), or it
            (and the previous one) is corrupt, not a qdmod checkpoint, or lacks an entry
            or has one of the wrong type; the message names the file. Nothing in
            ``run_dir`` is changed then.
        qdmod.lineage.LineageError
            If the lineage store does not hold the checkpoint's batches intact, or
            cannot be opened or written (a full disk); the message names it.
        qdmod.run.files.RunFolderError
            If ``config.json`` differs from what the run wrote, or (to start again)
            cannot be read or does not describe a run; the message names it.
        TypeError, ValueError
            For a ``run_dir``, ``workers`` or ``callbacks`` of the wrong type or value.
        """
        from qdmod.run.resume import resume

        return resume(cls, run_dir, workers=workers, executor=executor, callbacks=callbacks,
                      trust_checkpoint=trust_checkpoint)

    # -- results -------------------------------------------------------------------

    @property
    def metrics(self) -> pd.DataFrame:
        """One row per told batch (columns :data:`qdmod.metrics.METRIC_COLUMNS`)."""
        import pandas as pd
        return pd.DataFrame(self.state.metrics, columns=list(METRIC_COLUMNS))

    def population(self) -> pd.DataFrame:
        """The strategy's current population as a DataFrame."""
        frame = self.strategy.population().to_frame(list(self.task.descriptor_space.names))
        for name, values in self.strategy.population_extras().items():
            frame[name] = values
        return frame

    def result(self) -> Result:
        """The run so far: archive, metrics, population and configuration.

        The result holds a copy of the strategy's archive, so it does not change when
        the run goes on, and its lineage store holds every batch so far (the batches
        still queued for writing are written first).
        """
        for callback in self.callbacks:
            callback.on_flush(self)
        config = self.config
        config["evaluations"] = self.evaluations
        archive = copy_archive(self.strategy.archive)
        all_time = getattr(self.strategy, "all_time_archive", None)  # population strategies
        return Result(
            archive=archive,
            all_time_archive=archive if all_time is None else copy_archive(all_time),
            metrics=self.metrics,
            population=self.population(),
            config=config,
            lineage=self.lineage_store,
            representation=self.task.representation,
            descriptor_names=tuple(self.task.descriptor_space.names),
        )

    def close(self) -> None:
        """Releases the evaluation backend, closes the lineage store and frees the run folder.

        The store is removed if it was in a temporary directory: give a ``run_dir`` to
        keep it. The run folder's lock is released last, so another writer may take the
        folder once this returns.
        """
        try:
            self._evaluator.close()
            for callback in self.callbacks:
                callback.on_close(self)
        finally:
            self._release_lock()

    def _release_lock(self) -> None:
        """Releases the run folder's lock, if this Optimizer holds one."""
        run_lock = getattr(self, "_run_lock", None)
        if run_lock is not None:
            run_lock.release()

    def __enter__(self) -> Optimizer:
        """The optimizer, closed on leaving a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Closes the optimizer (:meth:`close`) on leaving a ``with`` block."""
        self.close()

    def __repr__(self) -> str:
        """The strategy, task, seed and evaluations so far, as ``Optimizer(...)``."""
        return (
            f"Optimizer(strategy={self.strategy!r}, task={self.task!r}, seed={self.seed}, "
            f"evaluations={self.evaluations})"
        )


__all__ = ["OK", "Optimizer"]
