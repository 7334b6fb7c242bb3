"""Building an Optimizer from a run folder: from its checkpoint, or from its config.

:meth:`qdmod.Optimizer.resume` is :func:`resume`. A folder with a checkpoint continues
from it (the run's own callbacks rebuilt from the states the checkpoint saved, by their
:attr:`~qdmod.Callback.state_key`); a folder stopped before its first checkpoint starts
again from the beginning, as its ``config.json`` describes it (:func:`restart`).
"""

from __future__ import annotations

import time
import warnings
from concurrent.futures import Executor
from pathlib import Path
from typing import TYPE_CHECKING, Any

from qdmod.callbacks import Callback, in_order, resumable_callback
from qdmod.errors import CheckpointError, RunFolderError, one_line
from qdmod.evaluation.evaluator import Evaluator
from qdmod.lineage.recorder import LINEAGE_NAME
from qdmod.run.arguments import check_callbacks, check_run_dir, check_workers
from qdmod.run.checkpoint_format import (
    CHECKPOINT_NAME,
    PICKLED_VERSIONS,
    read_checkpoint,
)
from qdmod.run.files import read_json
from qdmod.run.lock import RunLock
from qdmod.run.manifest import verify
from qdmod.run.restart import has_checkpoint, restart_settings
from qdmod.run.result import CONFIG_NAME, METRICS_NAME
from qdmod.run.state import RunState

if TYPE_CHECKING:
    from qdmod.optimizer import Optimizer

__all__ = ["checked_state", "restart", "resume"]


def resume(cls: type[Optimizer], run_dir: str | Path, *, workers: int = 1,
           executor: Executor | Any | None = None, callbacks: Any = (),
           trust_checkpoint: bool = False) -> Optimizer:
    """The run of ``run_dir``, ready to continue: :meth:`qdmod.Optimizer.resume`.

    ``cls`` is the Optimizer class to build (a subclass builds itself). The folder's
    lock is taken first and held by the Optimizer returned; on any error it is
    released and nothing in ``run_dir`` is changed.
    """
    check_run_dir(run_dir)
    check_workers(workers, executor, warn=False)  # warns once the run is read
    user_callbacks = check_callbacks(callbacks)
    if any(c.state_key is not None for c in user_callbacks):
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
                every = read_json(run_dir / CONFIG_NAME).get("checkpoint_every")
                if every is None:
                    raise CheckpointError(
                        f"no checkpoint at {run_dir / CHECKPOINT_NAME}: the run in "
                        f"{run_dir} finished without checkpoints (no checkpoint_every), so "
                        "there is nothing to continue from; run it again with the larger "
                        "budget")
                raise CheckpointError(
                    f"no checkpoint at {run_dir / CHECKPOINT_NAME}: the run in {run_dir} "
                    f"wrote one every {every} batches (its config.json says "
                    "checkpoint_every), but neither it nor the previous one is there: they "
                    "were deleted or moved; restore them from a copy, or run it again")
            return restart(cls, run_dir, run_lock, workers, executor, user_callbacks)
        loaded: list[RunState] = []
        trust = bool(trust_checkpoint)
        read_checkpoint(run_dir, check=lambda data: loaded.append(checked_state(data, trust)),
                        trust=trust)
        state = loaded[-1]
        own = [resumable_callback(key).from_state(value, state.batches, run_dir)
               for key, value in state.callbacks.items()]
        check_workers(workers, executor)
        evaluator = Evaluator(state.task, workers=workers, executor=executor)
    except BaseException:
        if run_lock is not None:
            run_lock.release()
        raise
    return cls._assembled(state=state, run_dir=run_dir, callbacks=in_order([*own, *user_callbacks]),
                          evaluator=evaluator, run_lock=run_lock,
                          started=time.perf_counter() - state.elapsed)


def restart(cls: type[Optimizer], run_dir: Path, run_lock: RunLock, workers: int,
            executor: Executor | Any | None, callbacks: list[Callback]) -> Optimizer:
    """The run of ``run_dir/config.json``, from the beginning (see :func:`resume`).

    ``run_lock`` is the folder's lock, held; the new Optimizer keeps it.

    Raises
    ------
    qdmod.RunFolderError
        If the config does not describe a run that can start again (the message says
        how to re-run it).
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
    try:
        opt = cls._built(run_lock, task=task, workers=workers, executor=executor,
                         callbacks=callbacks, run_dir=run_dir, initial_genomes=None,
                         **settings)
    except (TypeError, ValueError, KeyError) as exc:  # its strategy or parameters
        raise cannot(exc) from None
    opt.budget = budget
    try:
        warnings.warn(f"{run_dir} has no checkpoint (the run stopped before its first "
                      f"one): starting it again from the beginning, as {path} describes it"
                      + ("" if partial is None or not partial.exists() else
                         f"; its partial lineage store {partial} is replaced"),
                      RuntimeWarning, stacklevel=4)
        if partial is not None:  # only now: a run that cannot start again keeps it
            for name in (partial.name, f"{partial.name}-wal", f"{partial.name}-shm"):
                partial.with_name(name).unlink(missing_ok=True)
    except BaseException:
        opt.close()
        raise
    return opt


def checked_state(state: dict[str, Any], trust: bool) -> RunState:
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
        resumable_callback(key).check_state(value)
    return run_state
