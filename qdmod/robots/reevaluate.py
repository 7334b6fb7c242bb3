"""Re-evaluation of a robot run's elites from fresh starts: the corrected archive.

A recorded fitness is one sample (or the median of a few) of a sensitive process, and
an archive keeps, in each cell, the luckiest sample it saw. The uncertain-QD literature
(Flageat & Cully 2023, "Uncertain Quality-Diversity"; QDax's re-evaluation utilities)
therefore re-evaluates the elites and reports the *corrected* archive. Here each elite
is simulated from ``samples`` fresh starts moved by 1 mm and turned by up to 1 mrad
(:mod:`qdmod.robots.starts`, stream :data:`REEVALUATION_STREAM`: none of them is a
start the run used), under the run's own task and physics, and its median is its
corrected fitness:

* **corrected QD-score**: the sum of the medians (an elite unstable from a fresh start
  counts 0), beside the recorded QD-score of the same elites;
* **corrected best fitness**: the largest median, and whose it is;
* **reproduced**: the fraction of elites whose median is within 10 % (or 2 cm) of the
  fitness they recorded (:func:`qdmod.robots.audit.converged`).

``qdmod reevaluate RUN`` writes ``reevaluation.csv`` (one row per elite) and
``reevaluation.json`` (the summary) into the run folder; ``qdmod analyse`` shows the
corrected figures beside the recorded ones when they are there.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.analysis.corrected import SUMMARY_FILE, TABLE_FILE
from qdmod.checks import check_int
from qdmod.robots.audit import converged, run_robots
from qdmod.robots.encoding import from_json
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.morphology import Morphology
from qdmod.task import Task

#: The starts' stream of a re-evaluation.
REEVALUATION_STREAM = "reevaluate"
#: Fresh starts per elite by default.
REEVALUATION_SAMPLES = 5


def fresh_task(task_config: dict[str, Any], samples: int = REEVALUATION_SAMPLES,
               seed: int = 0) -> Locomotion:
    """The run's robot task, evaluating each robot from ``samples`` fresh starts.

    Parameters
    ----------
    task_config : dict
        The run's recorded task (``config.json``'s ``task``).
    samples : int
        Fresh starts per robot.
    seed : int
        Which fresh starts: each seed is a stream of its own.
    """
    samples = check_int("samples", samples, 1)
    seed = check_int("seed", seed, 0)
    config = {k: v for k, v in task_config.items()
              if k not in ("samples", "start_stream")}
    base = Locomotion.from_config(config)
    return Locomotion.from_config({**base.config(), "samples": samples,
                                   "start_stream": f"{REEVALUATION_STREAM}/{seed}"})


def reevaluate_genomes(task: Locomotion, genomes: list[Morphology], workers: int = 1
                       ) -> pd.DataFrame:
    """Each robot's fitness from the task's starts: median, min, max and every sample.

    Parameters
    ----------
    task : Locomotion
        A task from :func:`fresh_task` (or any robot task with ``samples``).
    genomes : list of Morphology
    workers : int
        Worker processes; the samples of all robots are spread over them.

    Returns
    -------
    pandas.DataFrame
        One row per robot: its descriptors (by the task's names), ``median``, ``min``,
        ``max``, ``status``, ``error`` and ``samples`` (the fitness per start,
        space-separated).
    """
    from qdmod.evaluation.evaluator import Evaluator

    array = np.empty(len(genomes), dtype=object)
    array[:] = genomes
    with Evaluator(task, workers=check_int("workers", workers, 1)) as evaluator:
        result = evaluator.evaluate(array)
    info = result.info or {}
    samples = np.asarray(info.get("fitness_samples", np.full((len(genomes), 0), np.nan)))
    descriptors = {name: result.descriptors[:, j]
                   for j, name in enumerate(task.descriptor_space.names)}
    return pd.DataFrame({
        **descriptors,
        "median": result.fitness,
        "min": info.get("fitness_min", np.full(len(genomes), np.nan)),
        "max": info.get("fitness_max", np.full(len(genomes), np.nan)),
        "status": result.status,
        "error": result.errors,
        "samples": [" ".join(f"{v:.6g}" for v in row) for row in samples],
    })


@dataclass
class Reevaluation:
    """A run's elites re-evaluated from fresh starts.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per elite, best recorded first: ``id``, the descriptors, ``recorded``,
        ``median``, ``min``, ``max``, ``spread`` (max - min), ``reproduced``,
        ``status``, ``error``, ``samples``.
    samples : int
        Fresh starts per elite.
    seed : int
        Which fresh starts.
    """

    table: pd.DataFrame
    samples: int
    seed: int = 0

    def summary(self) -> dict[str, Any]:
        """The corrected figures beside the recorded ones, as JSON-able values."""
        table = self.table
        median = table["median"].to_numpy(dtype=float)
        recorded = table["recorded"].to_numpy(dtype=float)
        ok = np.isfinite(median)
        best = int(np.nanargmax(np.where(ok, median, -np.inf))) if ok.any() else None
        return {
            "samples": self.samples,
            "seed": self.seed,
            "elites": len(table),
            "recorded_qd_score": float(np.nansum(recorded)),
            "corrected_qd_score": float(np.sum(median[ok])),
            "recorded_best_fitness": float(np.nanmax(recorded)) if len(table) else math.nan,
            "corrected_best_fitness": float(median[best]) if best is not None else math.nan,
            "corrected_best_id": int(table["id"].iloc[best]) if best is not None else None,
            "recorded_best_id": int(table["id"].iloc[int(np.nanargmax(recorded))])
            if len(table) else None,
            "recorded_best_median": float(median[int(np.nanargmax(recorded))])
            if len(table) else math.nan,
            "reproduced_fraction": float(table["reproduced"].mean()) if len(table) else 0.0,
            "unstable": int((~ok).sum()),
        }

    def save(self, run_dir: str | Path) -> tuple[Path, Path]:
        """Writes :data:`TABLE_FILE` and :data:`SUMMARY_FILE` into ``run_dir``."""
        run_dir = Path(run_dir)
        table, summary = run_dir / TABLE_FILE, run_dir / SUMMARY_FILE
        self.table.to_csv(table, index=False)
        values = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                  for k, v in self.summary().items()}
        summary.write_text(json.dumps(values, indent=2) + "\n")
        return table, summary


def reevaluate_run(run_dir: str | Path, samples: int = REEVALUATION_SAMPLES,
                   top: int | None = None, workers: int = 1, seed: int = 0) -> Reevaluation:
    """Re-evaluates a robot run's elites (its final population) from fresh starts.

    Parameters
    ----------
    run_dir : str or Path
        A saved run of the robot task.
    samples : int
        Fresh starts per elite (>= 1).
    top : int, optional
        Only the ``top`` best recorded elites (default: every elite).
    workers : int
        Worker processes.
    seed : int
        Which fresh starts.

    Raises
    ------
    ValueError
        Not a robot run, or one without robots to re-evaluate; bad ``samples``, ``top``,
        ``workers`` or ``seed`` (named).
    """
    samples = check_int("samples", samples, 1)
    workers = check_int("workers", workers, 1)
    if top is not None:
        top = check_int("top", top, 1)
    task_config, table = run_robots(run_dir, top if top is not None else 2 ** 31)
    if not len(table):
        raise ValueError(f"{run_dir} has no robot with a fitness to re-evaluate")
    task = fresh_task(task_config, samples, seed)
    genomes = [from_json(text) for text in table["genome"]]
    fresh = reevaluate_genomes(task, genomes, workers)
    out = pd.DataFrame({"id": table["id"].astype(int)})
    names = list(task.descriptor_space.names)
    out[names] = fresh[names]
    out["recorded"] = table["fitness"].to_numpy(dtype=float)
    out = pd.concat([out, fresh[["median", "min", "max"]]], axis=1)
    out["spread"] = out["max"] - out["min"]
    out["reproduced"] = [converged(m, r) for m, r in zip(out["median"], out["recorded"],
                                                        strict=True)]
    out = pd.concat([out, fresh[["status", "error", "samples"]]], axis=1)
    return Reevaluation(out, samples, seed)


def fresh_note(task: Task, genome: Morphology, workers: int = 1,
               samples: int = REEVALUATION_SAMPLES) -> str:
    """What ``qdmod run`` says of its best robot: its median over fresh starts.

    Parameters
    ----------
    task : Task
        The run's task (one that is auditable: its config names the robot task).
    genome : Morphology
        The best robot.
    workers : int
        Worker processes for its ``samples`` simulations.
    samples : int
        Fresh starts.
    """
    row = reevaluate_genomes(fresh_task(task.config(), samples), [genome], workers).iloc[0]
    if not math.isfinite(row["median"]):
        return f"unstable from a fresh start ({row['error']})"
    return (f"from {samples} fresh starts 1 mm apart it walks {row['median']:.4g} m "
            f"(median; {row['min']:.4g} to {row['max']:.4g})")

