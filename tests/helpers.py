"""Small tasks shared by the tests."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import qdmod
from qdmod.representations import GaussianVector


class LineTask(qdmod.Task):
    """1-D genomes; descriptor = genome, fitness = -|genome - 5| (10 cells over [0, 10])."""

    name = "line"

    def __init__(self) -> None:
        self.representation = GaussianVector(1, sigma=1.0, x0=5.0)
        self.descriptor_space = qdmod.DescriptorSpace(("x",), (0.0,), (10.0,), (10,))

    def evaluate(self, genomes: np.ndarray) -> qdmod.Evaluations:
        x = np.asarray(genomes, dtype=float)[:, 0]
        return qdmod.Evaluations(-np.abs(x - 5.0), x[:, None])

    def __repr__(self) -> str:
        return "LineTask()"


class FlakySphere(qdmod.tasks.Sphere):
    """A sphere whose evaluation raises for some genomes and returns NaN for others."""

    name = "flaky-sphere"

    def evaluate(self, genomes: np.ndarray) -> qdmod.Evaluations:
        genomes = np.asarray(genomes, dtype=float)
        if (genomes[:, 0] > 0.8).any():
            raise RuntimeError("simulated crash on a broken genome")
        result = super().evaluate(genomes)
        fitness = result.fitness.copy()
        fitness[genomes[:, 1] > 0.8] = np.nan
        return qdmod.Evaluations(fitness, result.descriptors)


class ProcessCountingSphere(qdmod.tasks.Sphere):
    """A sphere that reports, as a second output, how often this copy was called.

    Its lazily built "expensive state" is a counter created on first use in each
    process; the test reads it back through ``Evaluations.errors`` of ok rows.
    """

    name = "counting-sphere"

    def evaluate(self, genomes: np.ndarray) -> qdmod.Evaluations:
        state = self.__dict__.setdefault("_state", {"pid": os.getpid(), "calls": 0})
        state["calls"] += 1
        result = super().evaluate(genomes)
        note = np.full(len(genomes), f"{state['pid']}:{state['calls']}", dtype=object)
        return qdmod.Evaluations(result.fitness, result.descriptors, errors=note)


def run_metrics(strategy: str, task: qdmod.Task, evaluations: int, seed: int, **params):
    """Runs the Optimizer and returns (result, optimizer)."""
    opt = qdmod.Optimizer(strategy=strategy, task=task, seed=seed, strategy_params=params)
    return opt.run(evaluations), opt


class WorkerKillingSphere(qdmod.tasks.Sphere):
    """A sphere whose evaluation kills its process for genomes with x[0] > 1.2 (as a
    segfault in a simulator would), except in the main process."""

    name = "worker-killing-sphere"

    def __init__(self, dim: int, main_pid: int) -> None:
        super().__init__(dim=dim)
        self.main_pid = main_pid

    def evaluate(self, genomes: np.ndarray) -> qdmod.Evaluations:
        genomes = np.asarray(genomes, dtype=float)
        if os.getpid() != self.main_pid and (genomes[:, 0] > 1.2).any():
            os._exit(11)
        return super().evaluate(genomes)


def ctrl_c_reaches_it() -> None:
    """A ``preexec_fn`` giving the child the default SIGINT disposition.

    A test runner started in the background of a non-interactive shell (``pytest &``, a
    CI step, ``nohup``) ignores SIGINT, every child inherits that, and Python then
    installs no KeyboardInterrupt handler: a test's Ctrl-C would go unheard.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def kill_when_ready(script: str, ready, timeout: float = 120.0) -> int:
    """Runs ``script`` in a new Python process, SIGKILLs it once ``ready()`` is true
    (``ready`` may raise while the files it reads are not there yet), returns its code."""
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.time() + timeout
        while time.time() < deadline and proc.poll() is None:
            time.sleep(0.2)
            try:
                if ready():
                    break
            except Exception:
                continue
        os.kill(proc.pid, signal.SIGKILL)
        return proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()


@contextlib.contextmanager
def registered_task(name: str, entry_point, **options) -> Iterator[qdmod.tasks.TaskSpec]:
    """``qdmod.tasks.register_task(name, entry_point, **options)`` for the ``with`` block
    only: the registry is restored afterwards."""
    from qdmod.tasks import registry

    saved = registry.TASKS.snapshot()
    try:
        yield qdmod.tasks.register_task(name, entry_point, **options)
    finally:
        registry.TASKS.restore(saved)


def info_of(genomes: np.ndarray) -> dict[str, np.ndarray]:
    """The info :class:`InfoSphere` returns: element-wise, so a row's values do not
    depend on the rows evaluated with it (``spread (n,)``, ``samples (n, 3)``)."""
    g = np.asarray(genomes, dtype=float)
    samples = np.stack([g[:, 0] * 2.0, g[:, 1] + g[:, 2], g[:, 3] / 3.0], axis=1)
    samples[g[:, 2] > 0.5, 1] = np.nan
    return {"spread": g[:, 0] - g[:, 1], "samples": samples}


class InfoSphere(qdmod.tasks.Sphere):
    """A sphere returning :func:`info_of`; genomes with x[0] > 1 raise (their batch is
    evaluated genome by genome), those with x[1] > 1 are unstable (and keep their info)."""

    name = "info-sphere"
    pickled_state = True  # not registered: its checkpoints hold it as a pickle

    def evaluate(self, genomes: np.ndarray) -> qdmod.Evaluations:
        genomes = np.asarray(genomes, dtype=float)
        if (genomes[:, 0] > 1.0).any():
            raise RuntimeError("simulated crash on a broken genome")
        result = super().evaluate(genomes)
        status = np.where(genomes[:, 1] > 1.0, "unstable", "ok").astype(object)
        return qdmod.Evaluations(result.fitness, result.descriptors, status=status,
                                 info=info_of(genomes))


def as_before_manifests(folder: Path) -> Path:
    """Makes the run folder ``folder`` look written by qdmod 0.1, which wrote no manifest.

    Removes ``manifest.json`` and the ``versions`` entry of ``config.json`` (qdmod 0.1
    recorded none): the folder is then read without the manifest's check, so a test can
    reach the readers' own errors. Without the second step the missing manifest is
    itself the error (:func:`qdmod.run.manifest.verify`).
    """
    (folder / "manifest.json").unlink()
    config = json.loads((folder / "config.json").read_text())
    config.pop("versions", None)
    (folder / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    return folder
