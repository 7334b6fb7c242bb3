"""The verdicts of the paper's findings, on tables whose answer is known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from qdmod.analysis import FITNESS_MODELS, fit_fitness_model
from qdmod.paper import findings
from qdmod.paper.report import _ancestor_findings, _fitness_model_lines, sweep_models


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


def test_the_ancestor_claim_is_checked_once_per_count_and_says_which() -> None:
    # SOFO has the fewest distinct ancestors but by far the most with multiplicity.
    perf = pd.DataFrame([{"group": g, "strategy": g, "num_ancestors": distinct + i,
                          "log10_ancestors_multiplicity": log10 + 0.01 * i}
                         for g, distinct, log10 in (("SOFO", 200, 40.0), ("MOFD", 900, 3.0),
                                                    ("QDSA", 600, 4.0))
                         for i in range(6)])
    distinct, with_multiplicity = _ancestor_findings(perf, ["SOFO", "MOFD", "QDSA"])
    assert "counted distinct: `num_ancestors`" in distinct.claim
    assert distinct.verdict == findings.NOT_REPRODUCED
    assert "counted with multiplicity" in with_multiplicity.claim
    assert "`log10_ancestors_multiplicity`" in with_multiplicity.claim
    assert with_multiplicity.verdict == findings.REPRODUCED
    # a table written without the count with multiplicity: the distinct claim only
    assert len(_ancestor_findings(perf.drop(columns=["log10_ancestors_multiplicity"]),
                                  ["SOFO", "MOFD", "QDSA"])) == 1


def test_the_genealogy_lists_every_model_and_gives_the_paper_readings_r2() -> None:
    rng = np.random.default_rng(2)
    table = pd.DataFrame({"run": np.repeat(np.arange(6), 5),
                          "evaluations": np.tile(np.arange(1, 6) * 100, 6),
                          "ancestry_coverage_reachable": rng.uniform(0.05, 1, 30),
                          "ancestry_qd_score": rng.uniform(1, 50, 30)})
    table["max_fitness"] = (np.log(table["ancestry_coverage_reachable"])
                            + 0.1 * table["ancestry_qd_score"] + rng.normal(0, 0.01, 30))
    lines, r2 = _fitness_model_lines(table)
    text = "\n".join(lines)
    assert r2 == pytest.approx(fit_fitness_model(table).rsquared) and r2 > 0.99
    for spec in FITNESS_MODELS:
        assert f"| `{spec.formula}` | {spec.points} |" in text
    assert text.count("the paper's (verdict)") == 1
    assert "\"logarithmic\" qualifies coverage alone" in text
    lines, r2 = _fitness_model_lines(table.head(3))
    assert np.isnan(r2) and "could not be fitted" in lines[0]
