"""Runs one :class:`~qdmod.paper.plan.RunSpec`, resumably, and keeps it once finished.

A run's directory holds its checkpoint while it runs and ``complete.json`` once its
result is saved. A robot performance run's best robots are then re-evaluated and audited
(:func:`check_best_robots`), and the finished run is packed into
``OUT/finished/KEY.tar.xz`` (:mod:`qdmod.paper.finished`), the file to commit; a packed
run is unpacked again (:func:`restore_finished`) instead of being run. Running a spec
again skips a complete run, resumes one with a checkpoint (bit for bit as if it had
never stopped) and restarts one that died before its first checkpoint. The Optimizer
holds the run directory's lock (:mod:`qdmod.run.lock`) while it runs and saves, so two
suites sharing a directory never write to one run at once: the second gets a
:class:`~qdmod.run.lock.RunLockedError`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.individuals import object_array
from qdmod.optimizer import Optimizer
from qdmod.paper.finished import finished_path, pack, unpack
from qdmod.paper.plan import RunSpec
from qdmod.paper.task_params import ROBOT_TASK
from qdmod.run.checkpoint_format import CHECKPOINT_NAME
from qdmod.run.lock import empty_run_dir
from qdmod.task import Task
from qdmod.tasks import make

#: Written into a run's directory once its result is saved.
COMPLETE = "complete.json"
#: Batches between checkpoints of a benchmark run.
CHECKPOINT_EVERY = 5
#: Fresh starts of that re-evaluation.
CHECK_STARTS = 5
#: The audit's table in a run's directory (as ``qdmod audit`` writes it).
AUDIT_FILE = "audit.csv"


def run_directory(root: str | Path, spec: RunSpec | str) -> Path:
    """Where the run ``spec`` (or the run keyed so) lives under the suite's ``root``."""
    return Path(root) / "runs" / (spec if isinstance(spec, str) else spec.key)


def is_complete(root: str | Path, spec: RunSpec) -> bool:
    """Whether ``spec``'s run finished and saved its result."""
    return (run_directory(root, spec) / COMPLETE).is_file()


def restore_finished(root: str | Path, specs: list[RunSpec]) -> list[str]:
    """Unpacks every packed finished run of ``specs`` whose run folder is not complete.

    After a fresh clone this puts the committed runs back under ``root/runs/``, where the
    suite skips them and the report reads them.

    Returns
    -------
    list of str
        The keys unpacked.
    """
    restored = []
    for spec in specs:
        packed = finished_path(root, spec)
        if packed.is_file() and not is_complete(root, spec):
            unpack(packed, run_directory(root, spec))
            restored.append(spec.key)
    return restored


def check_best_robots(spec: RunSpec, directory: str | Path, top: int = 10,
                      workers: int = 1) -> bool:
    """Re-evaluates and audits a finished robot performance run's best robots.

    The ``top`` best of the final population are re-evaluated from
    :data:`CHECK_STARTS` fresh starts (``reevaluation.csv`` and ``.json``,
    :func:`qdmod.robots.reevaluate.reevaluate_run`) and audited (``audit.csv``,
    :func:`qdmod.robots.audit.audit_run`). Each step is skipped when its file is
    there, so an interrupted check resumes; other runs are left alone.

    Returns
    -------
    bool
        Whether anything was computed.
    """
    from qdmod.analysis.corrected import SUMMARY_FILE
    from qdmod.robots.audit import audit_run
    from qdmod.robots.reevaluate import reevaluate_run

    if spec.task != ROBOT_TASK or spec.experiment != "performance" or top < 1:
        return False
    directory = Path(directory)
    computed = False
    if not (directory / SUMMARY_FILE).is_file():
        reevaluate_run(directory, samples=CHECK_STARTS, top=top,
                       workers=workers).save(directory)
        computed = True
    if not (directory / AUDIT_FILE).is_file():
        table = audit_run(directory, top=top, workers=workers)
        scratch = directory / f".{AUDIT_FILE}.tmp"
        table.to_csv(scratch, index=False)
        os.replace(scratch, directory / AUDIT_FILE)
        computed = True
    return computed


def share_unchanged_runs(root: str | Path, base: str | Path, specs: list[RunSpec],
                         base_specs: list[RunSpec]) -> list[str]:
    """Links into ``root`` the complete runs of the suite at ``base`` that ``specs`` repeat exactly.

    Those are the runs the suite's ablations leave unchanged (the spec of the same key in
    ``base_specs``, the unablated plan, equal but for the ablations' names) and whose
    source run, for a transfer, is unchanged too. An ablated suite then runs only what its
    defects change. Each link is a relative symbolic link; a run already under ``root`` is
    left alone.

    Returns
    -------
    list of str
        The keys linked.
    """
    unablated = {spec.key: spec for spec in base_specs}

    def unchanged(spec: RunSpec) -> bool:
        plain = unablated.get(spec.key)
        return (plain is not None
                and dataclasses.replace(spec, ablations=plain.ablations) == plain)

    same = {spec.key for spec in specs if unchanged(spec)}
    linked = []
    for spec in specs:
        if spec.key not in same or (spec.source is not None and spec.source not in same):
            continue  # the ablations change this run or the population it starts from
        plain = unablated[spec.key]
        source, target = run_directory(base, plain), run_directory(root, spec)
        if target.exists() or target.is_symlink() or not is_complete(base, plain):
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to(os.path.relpath(source.resolve(), target.parent.resolve()),
                          target_is_directory=True)
        linked.append(spec.key)
    return linked


def final_genomes(directory: str | Path, task: Task) -> np.ndarray:
    """A finished run's final population, best fitness first, as a genome batch.

    Raises
    ------
    ValueError
        The directory holds no saved population with genomes.
    """
    directory = Path(directory)
    genomes_file = directory / "population_genomes.jsonl"
    population_file = directory / "population.csv"
    if not genomes_file.is_file() or not population_file.is_file():
        raise ValueError(f"{directory} holds no saved population with genomes "
                         "(population.csv and population_genomes.jsonl)")
    lines = [line for line in genomes_file.read_text().splitlines() if line.strip()]
    fitness = pd.read_csv(population_file)["fitness"].to_numpy(np.float64)
    if len(lines) != len(fitness):
        raise ValueError(f"{genomes_file} has {len(lines)} genomes for {len(fitness)} "
                         "population rows")
    order = np.argsort(-np.nan_to_num(fitness, nan=-np.inf), kind="stable")
    return object_array([task.representation.deserialize(lines[i]) for i in order])


def make_task(spec: RunSpec) -> Task:
    """The task of ``spec`` (the robot task or its surrogate), made by name.

    It is made with :func:`qdmod.tasks.make`.
    """
    return make(spec.task, terrain=spec.terrain, **spec.task_params)


def execute(
    spec: RunSpec,
    root: str | Path,
    *,
    workers: int = 1,
    executor: Executor | Any | None = None,
    check_top: int = 0,
) -> dict[str, Any]:
    """Runs ``spec`` to completion (or skips it if complete), checks and packs it.

    A packed run (:func:`~qdmod.paper.finished.finished_path`) is unpacked instead of
    run. A finished robot performance run is then checked (:func:`check_best_robots`);
    the finished run is packed whenever anything changed or its packed file is missing.

    Parameters
    ----------
    spec : RunSpec
    root : str or Path
        The suite's output directory; the run goes to :func:`run_directory`.
    workers : int
        Local worker processes (ignored with ``executor``).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
    check_top : int
        Best robots of a robot performance run to check (0: none; the suite passes its
        scale's :attr:`~qdmod.paper.scales.Scale.check_top`).

    Returns
    -------
    dict
        ``key``, ``status`` ("ran", "resumed"; "checked" or "packed" for a finished run
        whose check or packed file was missing; "skipped" otherwise), ``evaluations``,
        ``best_fitness`` and ``seconds`` (wall time of this call).
    """
    directory = run_directory(root, spec)
    packed = finished_path(root, spec)
    if not is_complete(root, spec) and packed.is_file():
        unpack(packed, directory)
    start = time.perf_counter()
    status = "skipped"
    if not is_complete(root, spec):
        status = _run(spec, root, directory, workers, executor)
    if directory.is_symlink():  # shared from the suite without ablations, kept there
        summary = json.loads((directory / COMPLETE).read_text())
        return {**summary, "status": status, "seconds": time.perf_counter() - start}
    checked = check_best_robots(spec, directory, check_top, workers)
    if status != "skipped" or checked or not packed.is_file():
        pack(directory, packed)
        if status == "skipped":
            status = "checked" if checked else "packed"
    summary = json.loads((directory / COMPLETE).read_text())
    return {**summary, "status": status, "seconds": time.perf_counter() - start}


def _run(spec: RunSpec, root: str | Path, directory: Path, workers: int,
         executor: Executor | Any | None) -> str:
    """Runs (or resumes) ``spec`` until ``complete.json`` is written; "ran" or "resumed"."""
    if (directory / CHECKPOINT_NAME).is_file():
        status = "resumed"
        optimizer = Optimizer.resume(directory, workers=workers, executor=executor)
    else:
        status = "ran"
        task = make_task(spec)
        params = dict(spec.strategy_params)
        seeds = None
        if spec.source is not None:
            seeds = final_genomes(run_directory(root, spec.source), task)
            if spec.strategy == "map-elites":
                params["init_size"] = len(seeds)
        optimizer = Optimizer(
            spec.strategy, task, seed=spec.seed, workers=workers, executor=executor,
            strategy_params=params, run_dir=directory, checkpoint_every=CHECKPOINT_EVERY,
            initial_genomes=seeds,
        )
        # Died before its first checkpoint: nothing to keep (emptied holding the lock).
        empty_run_dir(directory)
    with optimizer:  # the result and complete.json are written holding the lock too
        result = optimizer.run(spec.evaluations)
        result.save(directory)
        last = result.metrics.iloc[-1]
        summary = {
            "key": spec.key,
            "evaluations": int(last["evaluations"]),
            "best_fitness": float(last["best_fitness"]),
            "run_seconds": float(last["elapsed_s"]),
            "source": spec.source,
        }
        (directory / COMPLETE).write_text(json.dumps(summary, indent=2) + "\n")
    return status
