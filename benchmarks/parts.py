"""The parts of ``qdmod bench perf``: what each measures, at which sizes.

Every part has default sizes (those of its script in ``benchmarks/``) and quick sizes
(the whole suite in about two to three minutes on a 2-core machine); the command line
may override single sizes (see :func:`benchmarks.suite.add_perf_arguments`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from benchmarks.measurement import Measurement

Sizes = Mapping[str, Any]


@dataclass(frozen=True)
class Part:
    """One part of the suite.

    Parameters
    ----------
    name : str
        Its name in ``--only`` and in the table's ``part`` column.
    summary : str
        What it measures (for ``--help``).
    measure : callable
        ``measure(sizes) -> list of Measurement``.
    defaults, quick : dict
        Its sizes by default and with ``--quick`` (the same keys).
    """

    name: str
    summary: str
    measure: Callable[[Sizes], list[Measurement]]
    defaults: dict[str, Any]
    quick: dict[str, Any] = field(default_factory=dict)

    def sizes(self, quick: bool, overrides: Sizes) -> dict[str, Any]:
        """The sizes to run at.

        Parameters
        ----------
        quick : bool
            Start from the quick sizes instead of the defaults.
        overrides : mapping
            Sizes given on the command line (None: not given); only the keys this part
            has are taken.

        Returns
        -------
        dict
        """
        sizes = {**self.defaults, **(self.quick if quick else {})}
        sizes.update({k: v for k, v in overrides.items() if k in sizes and v is not None})
        return sizes


def _robot(s: Sizes) -> list[Measurement]:
    from benchmarks.robot_eval import robot_eval_measurements, robot_eval_rows

    return robot_eval_measurements(list(robot_eval_rows(
        s["terrains"], s["cases"], s["robots"], s["sim_seconds"], s["repeats"], s["seed"])))


def _engines(s: Sizes) -> list[Measurement]:
    from benchmarks.engines import engine_measurements, engine_rows
    from benchmarks.random_robots import case_robots

    robots = case_robots(s["cases"], s["robots"], s["seed"])
    return engine_measurements(engine_rows(robots, s["sim_seconds"], 2.0, s["repeats"]),
                               s["sim_seconds"])


def _sphere(s: Sizes) -> list[Measurement]:
    from benchmarks.sphere_overhead import (
        sphere_overhead_measurements,
        sphere_overhead_runs,
    )

    return sphere_overhead_measurements(
        sphere_overhead_runs(s["iterations"], s["repeats"], s["seed"]))


def _lineage(s: Sizes) -> list[Measurement]:
    from benchmarks.lineage_overhead import (
        lineage_overhead_measurements,
        lineage_overhead_runs,
    )

    return lineage_overhead_measurements(
        lineage_overhead_runs(s["evaluations"], s["repeats"], s["sim_seconds"]))


def _rerun(s: Sizes) -> list[Measurement]:
    from benchmarks.rerun_overhead import rerun_overhead_measurements, rerun_overhead_rows

    rows = rerun_overhead_rows(s["evaluations"], s["batch_size"], s["sim_seconds"],
                               s["warmup_seconds"], s["repeats"], s["seed"])
    return rerun_overhead_measurements(pd.DataFrame(list(rows)))


def _parallel(s: Sizes) -> list[Measurement]:
    from benchmarks.parallel import parallel_measurements, parallel_runs

    return parallel_measurements(parallel_runs(s["robots"], s["sim_seconds"], s["repeats"]))


def _physics(s: Sizes) -> list[Measurement]:
    from benchmarks.exploits import exploit_measurements, exploit_table
    from benchmarks.still_robots import still_measurements, still_scan

    rows = exploit_measurements(exploit_table(robots=s["robots"], evaluations=s["evaluations"],
                                              sim_seconds=s["sim_seconds"], top=s["top"],
                                              seed=s["seed"]),
                                sim_seconds=s["sim_seconds"])
    if s["still_robots"] > 0:
        rows += still_measurements(still_scan(s["still_robots"]))
    return rows


def _ancestry(s: Sizes) -> list[Measurement]:
    from benchmarks.ancestry import ancestry_figures, ancestry_measurements

    return ancestry_measurements(ancestry_figures(
        s["evaluations"], s["dof"], s["resolution"], s["seed"], s["repeats"], s["strategy"]))


def _store(s: Sizes) -> list[Measurement]:
    from benchmarks.lineage_scale import lineage_scale_figures, lineage_scale_measurements

    return lineage_scale_measurements(lineage_scale_figures(
        s["individuals"], s["cells"], s["seed"]))


def _emitter(s: Sizes) -> list[Measurement]:
    from benchmarks.emitter_overhead import emitter_overhead_measurements, emitter_overhead_runs

    return emitter_overhead_measurements(emitter_overhead_runs(
        s["evaluations"], s["repeats"], s["seed"]))


def _import(s: Sizes) -> list[Measurement]:
    from benchmarks.import_time import import_time_figures, import_time_measurements

    return import_time_measurements(import_time_figures(s["repeats"]))


#: The parts, in the order they run.
PARTS: dict[str, Part] = {part.name: part for part in (
    Part("robot", "robot evaluation cost per robot size and terrain", _robot,
         {"terrains": ["flat", "wall", "ripple"], "cases": ["2/1", "5/2", "10/5", "20/10"],
          "robots": 10, "sim_seconds": 20.0, "repeats": 2, "seed": 0},
         {"terrains": ["flat"], "cases": ["10/5"], "repeats": 1}),
    Part("engines", "PyBullet and MuJoCo on the same robots, 2 to 20 modules: µs per step "
         "and their ratio", _engines,
         {"cases": ["2/1", "5/2", "10/5", "20/10"], "robots": 5, "sim_seconds": 20.0,
          "repeats": 1, "seed": 0},
         {"cases": ["10/5"], "robots": 2, "sim_seconds": 5.0}),
    Part("physics", "exploit checks (still robots, interpenetration, joint limits) and "
         "audit verdicts of random robots and evolved elites, the elites reproduced by "
         "fresh starts, robots held still", _physics,
         {"robots": 12, "evaluations": 800, "sim_seconds": 8.0, "top": 10, "seed": 0,
          "still_robots": 300},
         {"robots": 3, "evaluations": 120, "sim_seconds": 3.0, "top": 3, "still_robots": 10}),
    Part("sphere", "qdmod MAP-Elites against a raw pyribs loop on the 100-D sphere", _sphere,
         {"iterations": 1000, "repeats": 3, "seed": 1},
         {"iterations": 200, "repeats": 1}),
    Part("lineage", "lineage recording on a robot run", _lineage,
         {"evaluations": 200, "repeats": 3, "sim_seconds": 20.0},
         {"evaluations": 100, "repeats": 1, "sim_seconds": 3.0}),
    Part("rerun", "Rerun logging (RerunLogger) on a robot run", _rerun,
         {"evaluations": 200, "batch_size": 20, "sim_seconds": 5.0, "warmup_seconds": 1.0,
          "repeats": 3, "seed": 1},
         {"evaluations": 100, "repeats": 1}),
    Part("parallel", "robot evaluations/s in-process, in local processes and on Dask",
         _parallel,
         {"robots": 64, "sim_seconds": 20.0, "repeats": 3},
         {"robots": 16, "sim_seconds": 5.0, "repeats": 1}),
    Part("ancestry", "lineage store and stepping-stone metrics of a final population",
         _ancestry,
         {"evaluations": 100_000, "dof": 8, "resolution": 50, "seed": 1, "repeats": 3,
          "strategy": "map-elites"},
         {"evaluations": 20_000, "repeats": 1}),
    Part("store", "the lineage store at the paper's scale: a synthetic store of robot "
         "individuals, its size, writing cost and queries", _store,
         {"individuals": 1_000_000, "cells": 1000, "seed": 1},
         {"individuals": 20_000, "cells": 200}),
    Part("emitter", "CuriosityEmitter against pyribs' GaussianEmitter per ask/tell in a "
         "pyribs Scheduler", _emitter,
         {"evaluations": 20_000, "repeats": 5, "seed": 1},
         {"evaluations": 5_000, "repeats": 1}),
    Part("import", "import qdmod in fresh interpreters, and the heavy packages it loads",
         _import, {"repeats": 7}, {"repeats": 3}),
)}

def parse_parts(text: str) -> list[str]:
    """The parts named in ``--only``, in the suite's order.

    Parameters
    ----------
    text : str
        Comma-separated part names, e.g. "robot,sphere".

    Returns
    -------
    list of str

    Raises
    ------
    ValueError
        For an unknown or no part.
    """
    names = {name.strip().lower() for name in text.split(",") if name.strip()}
    unknown = sorted(names - set(PARTS))
    if unknown or not names:
        raise ValueError(f"unknown part{'s' if len(unknown) > 1 else ''} "
                         f"{', '.join(map(repr, unknown)) or repr(text)} "
                         f"(valid: {','.join(PARTS)})")
    return [name for name in PARTS if name in names]
