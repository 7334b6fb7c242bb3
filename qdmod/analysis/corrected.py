"""The corrected figures of re-evaluated runs, beside the recorded ones.

``qdmod reevaluate RUN`` (:mod:`qdmod.robots.reevaluate`) simulates a robot run's elites
from fresh starts and writes :data:`TABLE_FILE` and :data:`SUMMARY_FILE` into the run
folder. This module reads them back without the simulator, for ``qdmod analyse`` and the
paper suite's report.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

#: The files ``qdmod reevaluate`` writes into a run folder: one row per elite, and the
#: summary.
TABLE_FILE, SUMMARY_FILE = "reevaluation.csv", "reevaluation.json"


def load_summary(run_dir: str | Path) -> dict[str, Any] | None:
    """A run folder's re-evaluation summary, or None if it has none.

    Raises
    ------
    ValueError
        The file is there but is not a JSON object.
    """
    path = Path(run_dir) / SUMMARY_FILE
    if not path.is_file():
        return None
    try:
        value = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(value, dict):
        raise ValueError(f"{path} is not a JSON object")
    return value


def corrected_table(runs: Iterable[tuple[str, str, Path]]) -> pd.DataFrame:
    """One row per re-evaluated run: recorded and corrected QD-score and best fitness.

    Parameters
    ----------
    runs : iterable of (name, strategy, path)
        The runs; those without a re-evaluation are left out.

    Returns
    -------
    pandas.DataFrame
        Columns ``run``, ``strategy``, ``elites``, ``fresh starts``, ``QD-score
        recorded``, ``QD-score corrected``, ``best recorded``, ``its median``, ``best
        corrected``, ``reproduced``.
    """
    rows = []
    for name, strategy, path in runs:
        summary = load_summary(path)
        if summary is None:
            continue

        def value(key: str, summary: dict[str, Any] = summary) -> float:
            number = summary.get(key)
            return math.nan if number is None else float(number)

        rows.append({
            "run": name, "strategy": strategy, "elites": summary.get("elites"),
            "fresh starts": summary.get("samples"),
            "QD-score recorded": value("recorded_qd_score"),
            "QD-score corrected": value("corrected_qd_score"),
            "best recorded": value("recorded_best_fitness"),
            "its median": value("recorded_best_median"),
            "best corrected": value("corrected_best_fitness"),
            "reproduced": f"{100 * value('reproduced_fraction'):.0f} %",
        })
    return pd.DataFrame(rows)
