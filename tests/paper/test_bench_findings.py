"""The verdicts of the paper's findings, on tables whose answer is known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from qdmod.paper import findings
from qdmod.paper.report import sweep_models


def _frame(samples: dict[str, list[float]]) -> pd.DataFrame:
    return pd.DataFrame([{"group": g, "value": v} for g, values in samples.items()
                         for v in values])


def test_a_clear_winner_with_enough_runs_is_reproduced() -> None:
    frame = _frame({"A": [1, 2, 3, 4, 5, 6], "B": [7, 8, 9, 10, 11, 12],
                    "C": [13, 14, 15, 16, 17, 18]})
    found = findings.best_of("C is best", frame, "value", "C", ["A", "B", "C"])
    assert found.verdict == findings.REPRODUCED
    assert "C 15.5" in found.evidence


def test_a_winner_that_overlaps_is_not_significant() -> None:
    frame = _frame({"A": [1, 5, 3, 7, 2, 6], "B": [2, 6, 4, 8, 3, 7]})
    assert findings.best_of("B", frame, "value", "B", ["A", "B"]).verdict == \
        findings.NOT_SIGNIFICANT


def test_a_loser_is_not_reproduced_and_lowest_flips_the_claim() -> None:
    frame = _frame({"A": [1, 2, 3, 4, 5, 6], "B": [7, 8, 9, 10, 11, 12]})
    assert findings.best_of("A", frame, "value", "A", ["A", "B"]).verdict == \
        findings.NOT_REPRODUCED
    assert findings.best_of("A", frame, "value", "A", ["A", "B"], lowest=True).verdict == \
        findings.REPRODUCED


def test_two_runs_against_two_can_never_be_significant() -> None:
    assert findings.smallest_p(2, 2) == pytest.approx(1 / 3)
    assert findings.smallest_p(5, 5, comparisons=3) == pytest.approx(6 / 252)
    frame = _frame({"A": [0.0, 0.1], "B": [5.0, 6.0]})
    assert findings.best_of("B", frame, "value", "B", ["A", "B"]).verdict == \
        findings.TOO_FEW_RUNS
    assert findings.none_differ("same", frame, "value", ["A", "B"]).verdict == \
        findings.TOO_FEW_RUNS


def test_no_difference_is_reproduced_only_when_none_is_significant() -> None:
    same = _frame({"A": list(range(8)), "B": [v + 0.5 for v in range(8)],
                   "C": list(range(7, -1, -1))})
    assert findings.none_differ("same", same, "value", ["A", "B", "C"]).verdict == \
        findings.REPRODUCED
    apart = _frame({"A": list(range(8)), "B": list(range(100, 108))})
    assert findings.none_differ("same", apart, "value", ["A", "B"]).verdict == \
        findings.NOT_REPRODUCED


def test_a_missing_group_is_not_measured() -> None:
    frame = _frame({"A": [1, 2, 3]})
    assert findings.best_of("B", frame, "value", "B", ["A", "B"]).verdict == \
        findings.NOT_MEASURED
    assert findings.at_least("r2", float("nan"), 0.8, "R²").verdict == findings.NOT_MEASURED
    assert findings.at_least("r2", 0.9, 0.8, "R²").verdict == findings.REPRODUCED


def test_the_sweep_model_picks_the_grid_point_with_the_highest_fitness() -> None:
    rng = np.random.default_rng(1)
    rows = []
    for p_morph in (0.01, 0.1, 0.4):
        for sigma in (0.005, 0.05):
            for _ in range(3):
                fitness = (1.0 - 0.5 * np.log(p_morph / 0.4) ** 2 + 0.3 * np.log(sigma)
                           + rng.normal(0, 0.01))
                rows.append({"strategy": "S", "p_morph": p_morph, "sigma": sigma,
                             "best_fitness": fitness})
    models = sweep_models(pd.DataFrame(rows))
    assert models.loc[0, "best_p_morph"] == 0.4
    assert models.loc[0, "best_sigma"] == 0.05
    assert 0 < models.loc[0, "rsquared"] <= 1
