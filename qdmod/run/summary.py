"""What ``qdmod run`` and ``qdmod resume`` tell the user when a run ends.

What was run and how it did (with the fitness unit, the best individual's id, fitness
and descriptors), where its files are, and after a ``next:`` line the commands that
look at it next, one per line, to copy (``qdmod replay`` and ``qdmod audit`` for robot
runs, ``qdmod view``, ``qdmod analyse``). And, when a run is interrupted, the command
that continues it.
"""

from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path
from typing import Any

import pandas as pd

from qdmod.run.result import Result
from qdmod.task import REPLAYABLE, Task

__all__ = ["best_row", "finish_lines", "ignore_foreign_teardown", "interrupted_line"]


def _number(value: float) -> str:
    return f"{value:.4g}" if math.isfinite(value) else "none"


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    minutes, rest = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    if hours:
        return f"{hours} h {minutes:02d} min"
    return f"{minutes} min {rest:02d} s" if minutes else f"{rest} s"


def best_row(population: pd.DataFrame) -> dict[str, Any] | None:
    """The fittest row of a population frame (None if no row has a fitness)."""
    if population is None or "fitness" not in population or not len(population):
        return None
    fitness = pd.to_numeric(population["fitness"], errors="coerce")
    if fitness.isna().all():
        return None
    return dict(population.iloc[int(fitness.fillna(-math.inf).to_numpy().argmax())])


def finish_lines(result: Result, task: Task, out: str | Path, verb: str = "ran",
                 best_note: str = "") -> list[str]:
    """The lines that end a ``qdmod run`` (``verb`` "ran") or ``qdmod resume`` ("resumed").

    The summary, the files, ``next:``, then each next command on a line of its own,
    indented by two spaces.

    Parameters
    ----------
    result : qdmod.Result
        The finished run.
    task : qdmod.Task
        Its task: the fitness unit (:attr:`~qdmod.Task.fitness_unit`) and the descriptor
        names.
    out : str or Path
        The run folder the result was saved to.
    verb : str
        "ran" or "resumed".
    best_note : str
        Said of the best individual after its descriptors (the robot task's median over
        fresh starts, :func:`qdmod.robots.reevaluate.fresh_note`).
    """
    out = Path(out)
    last = result.metrics.iloc[-1]
    unit = f" {task.fitness_unit}" if task.fitness_unit else ""
    strategy = result.config.get("strategy", "?")
    head = (f"{strategy} {verb} on {task.name}: {int(last.evaluations)} evaluations in "
            f"{_duration(float(last.elapsed_s))}; coverage {last.coverage:.3f} of the grid "
            f"({last.coverage_reachable:.3f} of reachable cells), QD-score "
            f"{last.qd_score:.6g}")
    best = best_row(result.population)
    if best is not None:
        descriptors = ", ".join(f"{name} {_number(float(best[name]))}"
                                for name in task.descriptor_space.names if name in best)
        what = f" ({task.fitness_description})" if task.fitness_description else ""
        head += (f"; best fitness {_number(float(best['fitness']))}{unit}{what}, "
                 f"individual {int(best['id'])} ({descriptors})")
        if best_note:
            head += f"; {best_note}"
    folder = shlex.quote(str(out))
    files = sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("."))
    lines = [head, f"files in {out}: {', '.join(files)}"]
    nexts = []
    if best is not None and REPLAYABLE in task.capabilities and result.lineage is not None:
        nexts.append(f"qdmod replay {folder} --id {int(best['id'])}")
        # whether the best robots' fitnesses are physics or simulator artefacts
        nexts.append(f"qdmod audit {folder} --top 10")
    if any(out.glob("*.rrd")):
        nexts.append(f"qdmod view {folder}")
    nexts.append(f"qdmod analyse {folder} --out {shlex.quote(str(out / 'analysis'))}")
    lines.append("next:")
    lines.extend(f"  {command}" for command in nexts)
    return lines


def interrupted_line(out: str | Path) -> str:
    """What ``qdmod run`` and ``qdmod resume`` print on Ctrl-C: how to continue."""
    folder = shlex.quote(str(out))
    return (f"qdmod: interrupted; continue the run with 'qdmod resume {folder}' (from its "
            "last checkpoint, or from the start if it had none)")


def ignore_foreign_teardown(unraisable: Any) -> None:
    """``sys.unraisablehook`` after Ctrl-C: drops other libraries' errors in ``__del__``.

    An interrupt can land while a library builds an object (llvmlite, under numba, while
    pyribs compiles); the half-built object then fails in its ``__del__`` as the
    interpreter exits, and its "Exception ignored" traceback would be the last thing the
    user reads instead of how to resume. An unraisable error of qdmod's own is still
    shown (:func:`sys.__unraisablehook__`).
    """
    source = unraisable.object
    module = getattr(source, "__module__", None) or type(source).__module__ or ""
    if module.split(".")[0] == "qdmod":
        sys.__unraisablehook__(unraisable)
