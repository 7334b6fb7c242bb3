"""The Optimizer: ask -> evaluate -> tell, for every strategy on every task."""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from qdmod.callbacks import Callback, ProgressBar
from qdmod.checkpoint import (
    CHECKPOINT_NAME,
    PICKLED_VERSIONS,
    CheckpointError,
    read_checkpoint,
    write_checkpoint,
)
from qdmod.checkpointer import Checkpointer
from qdmod.checks import is_integer
from qdmod.errors import one_line
from qdmod.evaluation.evaluator import Evaluator
from qdmod.evaluation.validate import validate_evaluations
from qdmod.individuals import OK, Individuals
from qdmod.lineage import LineageRecorder, LineageStore
from qdmod.lineage.recorder import LINEAGE_NAME
from qdmod.manifest import save_files, verify
from qdmod.metrics import METRIC_COLUMNS, archive_metrics
from qdmod.optimizer_arguments import (
    check_arguments,
    check_callbacks,
    check_evaluations,
    check_genomes,
    check_run_dir,
    check_workers,
)
from qdmod.result import CONFIG_NAME, METRICS_NAME, Result, copy_archive, write_config
from qdmod.run_files import RunFolderError, read_json
from qdmod.run_lock import RunLock
from qdmod.run_restart import has_checkpoint, restart_settings
from qdmod.run_state import RunState, checkpoint_problem
from qdmod.strategies.base import Strategy
from qdmod.strategies.registry import make_strategy
from qdmod.task import Evaluations, Task
from qdmod.versions import package_versions

#: The run's own callbacks that a checkpoint saves and resume rebuilds, by state key.
RESUMABLE_CALLBACKS: dict[str, type[LineageRecorder] | type[Checkpointer]] = {
    LineageRecorder.state_key: LineageRecorder,
    Checkpointer.state_key: Checkpointer,
}


def _fresh_copy(seed: np.random.SeedSequence) -> np.random.SeedSequence:
    """``seed`` as it was before anything spawned from it (a strategy's setup spawns).

    Setting a strategy up again then gives the same streams.
    """
    return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key,
                                  pool_size=seed.pool_size)


def _ordered(callbacks: list[Callback]) -> list[Callback]:
    """The lineage recorder first, the checkpointer next, then every other callback in order.

    The checkpointer follows the recorder so that a checkpoint counts the batch just
    recorded; the other callbacks keep the order they were given in.
    """
    def rank(callback: Callback) -> int:
        return 0 if isinstance(callback, LineageRecorder) else \
            1 if isinstance(callback, Checkpointer) else 2
    return sorted(callbacks, key=rank)  # sorted is stable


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
        (``run_dir/run.lock``, see :mod:`qdmod.run_lock`) from its creation until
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
    qdmod.run_lock.RunLockedError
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
        self._setup(strategy, task, seed=seed, workers=workers, executor=executor,
                    strategy_params=strategy_params, callbacks=callbacks, run_dir=run_dir,
                    lineage=lineage, lineage_genomes=lineage_genomes,
                    checkpoint_every=checkpoint_every, initial_genomes=initial_genomes)

    def _setup(
        self,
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
    ) -> None:
        """What ``__init__`` does; ``run_lock``: the run folder's lock, already held."""
        # Every argument is checked before anything is built (a process pool, a
        # temporary lineage directory), so a bad one leaves nothing behind.
        check_arguments(task, seed, workers, strategy_params, run_dir, lineage,
                        lineage_genomes, checkpoint_every, executor)
        assert isinstance(task, Task)
        callbacks = self._own_callbacks(check_callbacks(callbacks), run_dir, lineage,
                                        lineage_genomes, checkpoint_every)
        seeds = None if initial_genomes is None else check_genomes(task, initial_genomes)
        made = make_strategy(strategy, **(strategy_params or {}))
        if any(isinstance(c, Checkpointer) for c in callbacks):
            problem = checkpoint_problem(made, task)
            if problem is not None:
                raise ValueError(f"this run cannot be checkpointed: {problem}")
        # A name without an init_size means the strategy's default initial population,
        # which run() may shrink to a smaller budget; any other is the user's choice.
        self._default_init_size = (isinstance(strategy, str)
                                   and "init_size" not in (strategy_params or {}))
        if seeds is not None:
            made.seed_population(seeds)
        seed_sequence = np.random.SeedSequence(seed)
        self.state = RunState(
            strategy=made, task=task,
            # A SeedSequence made from an int or None has an int entropy.
            seed=int(cast(int, seed_sequence.entropy)),
            seed_sequence=seed_sequence,
            initial_genomes=0 if seeds is None else len(seeds),
        )
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.callbacks = callbacks
        self._strategy_seed: np.random.SeedSequence | None = seed_sequence.spawn(1)[0]
        made.setup(task, _fresh_copy(self._strategy_seed))
        # The folder's lock before anything can write into it; argument checks first.
        self._run_lock = run_lock if run_lock is not None or self.run_dir is None \
            else RunLock.acquire(self.run_dir)
        try:
            self._evaluator = Evaluator(task, workers=workers, executor=executor)
        except BaseException:
            self._release_lock()
            raise
        self._pending: Individuals | None = None
        self._started = 0.0  # wall clock of the first ask()

    @staticmethod
    def _own_callbacks(
        callbacks: list[Callback],
        run_dir: str | Path | None,
        lineage: bool | str | Path,
        lineage_genomes: bool | None,
        checkpoint_every: int | None,
    ) -> list[Callback]:
        """The user's callbacks with the lineage recorder and checkpointer, in order.

        The recorder and checkpointer are those ``lineage=`` and ``checkpoint_every=`` ask
        for; the order is that of :func:`_ordered`.
        """
        recorders = [c for c in callbacks if isinstance(c, LineageRecorder)]
        checkpointers = [c for c in callbacks if isinstance(c, Checkpointer)]
        if len(recorders) > 1 or len(checkpointers) > 1:
            raise ValueError("callbacks may hold at most one LineageRecorder and one "
                             "Checkpointer")
        if recorders and lineage is not True:
            raise ValueError(f"callbacks hold a LineageRecorder but lineage={lineage!r}: "
                             "give one or the other")
        if checkpointers and checkpoint_every is not None:
            raise ValueError("callbacks hold a Checkpointer and checkpoint_every is given: "
                             "give one or the other")
        if checkpointers and run_dir is None:
            raise ValueError("a Checkpointer needs a run_dir to write checkpoints to")
        own: list[Callback] = []
        if lineage is not False and not recorders:
            path = None if lineage is True else Path(lineage)
            own.append(LineageRecorder(path, genomes=lineage_genomes))
        if checkpoint_every is not None:
            own.append(Checkpointer(checkpoint_every))
        return _ordered(own + callbacks)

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
        return next((c for c in self.callbacks if isinstance(c, LineageRecorder)), None)

    @property
    def checkpoint_every(self) -> int | None:
        """Batches between two checkpoints (None: no checkpoints)."""
        checkpointer = next((c for c in self.callbacks if isinstance(c, Checkpointer)), None)
        return None if checkpointer is None else checkpointer.every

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
            "checkpoint_every": self.checkpoint_every,
            "lineage": self._lineage_config(),
            "versions": package_versions(),
        }

    def _lineage_config(self) -> dict[str, Any] | None:
        """The ``lineage`` entry of :attr:`config`."""
        recorder = self.lineage
        if recorder is None:
            return None
        path = None
        if recorder.path is not None and not recorder.temporary:
            path = str(recorder.path)
            if self.run_dir is not None:
                try:
                    path = recorder.path.resolve().relative_to(
                        self.run_dir.resolve()).as_posix()
                except ValueError:
                    pass
        if path == LINEAGE_NAME and self.run_dir is not None:
            path = None
        return {"path": path, "genomes": recorder.genomes}

    # -- ask, tell, run ------------------------------------------------------------

    def ask(self) -> Individuals:
        """The next batch to evaluate, with ids and births assigned.

        Raises ``RuntimeError`` if the previous batch has not been told yet.
        """
        if self._pending is not None:
            raise RuntimeError("ask() called twice: tell() the pending batch first")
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
            raise RuntimeError("tell() called without a pending batch: ask() first")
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
        init: Any = getattr(self.strategy, "init_size", None)
        if self.evaluations or self._pending is not None or not is_integer(init) \
                or init <= budget or self._strategy_seed is None:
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
        strategy: Any = self.strategy  # elitism is an attribute of some strategies only
        if getattr(strategy, "elitism", 0) > budget:
            strategy.elitism = budget
        self.strategy.setup(self.task, _fresh_copy(self._strategy_seed))

    # -- checkpoints ---------------------------------------------------------------

    def checkpoint(self, path: str | Path | None = None) -> Path:
        """Writes a checkpoint (default ``run_dir/checkpoint.npz``) between two batches."""
        if self._pending is not None:
            raise RuntimeError("cannot checkpoint with a batch asked but not told")
        if path is None:
            if self.run_dir is None:
                raise ValueError("checkpoint() needs a path or the Optimizer's run_dir")
            path = self.run_dir / CHECKPOINT_NAME
        state = self.state
        state.elapsed = time.perf_counter() - self._started if state.next_id else 0.0
        state.callbacks = {
            key: callback.state(self.run_dir) for callback in self.callbacks
            if isinstance(callback, LineageRecorder | Checkpointer)
            and (key := callback.state_key) in RESUMABLE_CALLBACKS
        }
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
        checked against the folder's manifest (:mod:`qdmod.manifest`).

        A run stopped before its first checkpoint (``run_dir`` holds its
        ``config.json``, and maybe part of its lineage, but no checkpoint) starts again
        from the beginning, as its ``config.json`` describes it, with a warning saying so;
        the partial lineage store is replaced. It then ends as the uninterrupted run
        would have.

        Raises
        ------
        qdmod.run_lock.RunLockedError
            If another Optimizer (a run still going, another resume) holds ``run_dir``;
            the message names it. Nothing in ``run_dir`` is changed then.
        qdmod.checkpoint.UntrustedCheckpointError
            If the checkpoint holds a pickle and ``trust_checkpoint`` is False.
        qdmod.checkpoint.CheckpointError
            If there is no checkpoint (nor a ``config.json`` to start again from), or it
            (and the previous one) is corrupt, not a qdmod checkpoint, or lacks an entry
            or has one of the wrong type; the message names the file. Nothing in
            ``run_dir`` is changed then.
        qdmod.lineage.LineageError
            If the lineage store does not hold the checkpoint's batches intact, or
            cannot be opened or written (a full disk); the message names it.
        qdmod.run_files.RunFolderError
            If ``config.json`` differs from what the run wrote, or (to start again)
            cannot be read or does not describe a run; the message names it.
        TypeError, ValueError
            For a ``run_dir``, ``workers`` or ``callbacks`` of the wrong type or value.
        """
        check_run_dir(run_dir)
        check_workers(workers, executor, warn=False)  # warns once the run is read
        user_callbacks = check_callbacks(callbacks)
        if any(isinstance(c, LineageRecorder | Checkpointer) for c in user_callbacks):
            raise ValueError("resume() rebuilds the run's LineageRecorder and Checkpointer "
                             "from its checkpoint: do not pass them as callbacks")
        run_dir = Path(run_dir)
        if not run_dir.exists():
            raise CheckpointError(f"no checkpoint at {run_dir}: there is no such run folder")
        # Not a folder: left to read_checkpoint's error ("no checkpoint at ...").
        run_lock = RunLock.acquire(run_dir, create=False) if run_dir.is_dir() else None
        try:
            if run_dir.is_dir():
                verify(run_dir, [CONFIG_NAME])
            if run_lock is not None and not has_checkpoint(run_dir) \
                    and (run_dir / CONFIG_NAME).is_file():
                if (run_dir / METRICS_NAME).exists():  # finished, not stopped early
                    raise CheckpointError(
                        f"no checkpoint at {run_dir / CHECKPOINT_NAME}: the run in {run_dir} "
                        "finished without checkpoints (no checkpoint_every), so there is "
                        "nothing to continue from; run it again with the larger budget")
                return cls._restart(run_dir, run_lock, workers, executor, user_callbacks)
            loaded: list[RunState] = []
            read_checkpoint(run_dir, check=lambda data: loaded.append(
                _checked_state(data, bool(trust_checkpoint))), trust=bool(trust_checkpoint))
            state = loaded[-1]
            own = [RESUMABLE_CALLBACKS[key].from_state(value, state.batches, run_dir)
                   for key, value in state.callbacks.items()]
            check_workers(workers, executor)
            evaluator = Evaluator(state.task, workers=workers, executor=executor)
        except BaseException:
            if run_lock is not None:
                run_lock.release()
            raise
        opt = cls.__new__(cls)
        opt._run_lock = run_lock
        opt.state = state
        opt.run_dir = run_dir
        opt.callbacks = _ordered([*own, *user_callbacks])
        opt._default_init_size = False    # a resumed run has its initial population
        opt._strategy_seed = None
        opt._pending = None
        opt._started = time.perf_counter() - state.elapsed
        opt._evaluator = evaluator
        return opt

    @classmethod
    def _restart(cls, run_dir: Path, run_lock: RunLock, workers: int,
                 executor: Executor | Any | None, callbacks: list[Callback]) -> Optimizer:
        """The run of ``run_dir/config.json``, from the beginning (see :meth:`resume`).

        ``run_lock`` is the folder's lock, held; the new Optimizer keeps it.
        """
        path = run_dir / CONFIG_NAME

        def cannot(exc: BaseException) -> RunFolderError:
            return RunFolderError(f"{path} does not describe a run that can start again "
                                  f"({one_line(exc)}), and {run_dir} has no checkpoint: re-run "
                                  f"it with 'qdmod run ... --out {run_dir} --overwrite'")

        config = read_json(path)
        try:
            settings = restart_settings(config)
            from qdmod.tasks.registry import from_config

            task = from_config(settings.pop("task"))
        except (TypeError, ValueError, KeyError, ImportError) as exc:
            raise cannot(exc) from None
        budget = settings.pop("budget")
        lineage = settings["lineage"]
        if isinstance(lineage, str):  # a path of the run's choosing, relative to run_dir
            settings["lineage"] = lineage = run_dir / lineage
        partial = run_dir / LINEAGE_NAME if lineage is True else \
            None if lineage is False else Path(lineage)
        opt = cls.__new__(cls)
        try:
            opt._setup(task=task, workers=workers, executor=executor, callbacks=callbacks,
                       run_dir=run_dir, initial_genomes=None, run_lock=run_lock, **settings)
        except (TypeError, ValueError, KeyError) as exc:  # its strategy or parameters
            raise cannot(exc) from None
        opt.budget = budget
        try:
            warnings.warn(f"{run_dir} has no checkpoint (the run stopped before its first "
                          f"one): starting it again from the beginning, as {path} describes it"
                          + ("" if partial is None or not partial.exists() else
                             f"; its partial lineage store {partial} is replaced"),
                          RuntimeWarning, stacklevel=3)
            if partial is not None:  # only now: a run that cannot start again keeps it
                for name in (partial.name, f"{partial.name}-wal", f"{partial.name}-shm"):
                    partial.with_name(name).unlink(missing_ok=True)
        except BaseException:
            opt.close()
            raise
        return opt

    # -- results -------------------------------------------------------------------

    @property
    def metrics(self) -> pd.DataFrame:
        """One row per told batch (columns :data:`qdmod.metrics.METRIC_COLUMNS`)."""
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
        if self.lineage is not None:
            self.lineage.flush()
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
            if self.lineage is not None:
                self.lineage.close()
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


def _checked_state(state: dict[str, Any], trust: bool) -> RunState:
    """The ``read_checkpoint`` check: the good :class:`RunState` that ``state`` makes.

    A version 3 checkpoint is data (:meth:`RunState.from_data`), an older one a pickled
    dict. Its callbacks' states must be good too, so that a bad latest checkpoint falls
    back to the previous.
    """
    if state.get("version") in PICKLED_VERSIONS:
        run_state = RunState.from_dict(state)
    else:
        run_state = RunState.from_data(state, trust=trust)
    for key, value in run_state.callbacks.items():
        if key not in RESUMABLE_CALLBACKS:
            raise ValueError(f"it has state for an unknown callback {key!r}")
        RESUMABLE_CALLBACKS[key].check_state(value)
    return run_state


__all__ = ["OK", "RESUMABLE_CALLBACKS", "Optimizer"]
