"""The verdicts of the paper's findings, on tables whose answer is known."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from qdmod.analysis import FITNESS_MODELS, fit_fitness_model
from qdmod.paper import findings
from qdmod.paper.report import _ancestor_findings, _fitness_model_lines, sweep_models


def _frame(samples: dict[str, list[float]]) -> pd.DataFrame:
    return pd.DataFrame([{"group": g, "value": v} for g, values in samples.items()
                         for v in values])


def _overlapping(n: int) -> pd.DataFrame:
    """A and B interleaved, B's mean 0.5 ahead: no test can tell them apart."""
    return _frame({"A": [float(v) for v in range(n)], "B": [v + 0.5 for v in range(n)]})


def test_a_clear_winner_with_enough_runs_is_reproduced() -> None:
    frame = _frame({"A": [1, 2, 3, 4, 5, 6], "B": [7, 8, 9, 10, 11, 12],
                    "C": [13, 14, 15, 16, 17, 18]})
    found = findings.best_of("C is best", frame, "value", "C", ["A", "B", "C"])
    assert found.verdict == findings.REPRODUCED
    assert "C 15.5" in found.evidence


def test_many_runs_and_a_large_difference_are_reproduced() -> None:
    rng = np.random.default_rng(3)
    frame = _frame({"A": list(rng.normal(0, 1, 30)), "B": list(rng.normal(0, 1, 30)),
                    "C": list(rng.normal(2, 1, 30))})
    found = findings.best_of("C is best", frame, "value", "C", ["A", "B", "C"])
    assert found.verdict == findings.REPRODUCED
    assert "power 0.70 at Cohen's d = 0.8 (n = 30 v 30, 30 v 30)" in found.evidence
    assert findings.all_differ("all", frame, "value", ["A", "C"]).verdict == \
        findings.REPRODUCED


def test_with_power_an_overlapping_winner_is_not_significant() -> None:
    frame = _overlapping(30)
    assert findings.power(30, 30) >= findings.MIN_POWER
    assert findings.best_of("B", frame, "value", "B", ["A", "B"]).verdict == \
        findings.NOT_SIGNIFICANT
    # the mean ordered otherwise, with tests that would have seen the paper's effect
    assert findings.best_of("A", frame, "value", "A", ["A", "B"]).verdict == \
        findings.NOT_REPRODUCED
    assert findings.all_differ("all", frame, "value", ["A", "B"]).verdict == \
        findings.NOT_SIGNIFICANT


def test_below_half_power_a_test_that_finds_nothing_is_inconclusive() -> None:
    # 6 runs against 6 can reach p < 0.05 (smallest p 0.002), but would see a large
    # effect only a quarter of the time
    assert findings.smallest_p(6, 6) < findings.ALPHA
    assert findings.power(6, 6) < findings.MIN_POWER
    frame = _overlapping(6)
    for found in (findings.best_of("B", frame, "value", "B", ["A", "B"]),
                  findings.best_of("A", frame, "value", "A", ["A", "B"]),
                  findings.all_differ("all", frame, "value", ["A", "B"]),
                  findings.none_differ("same", frame, "value", ["A", "B"])):
        assert found.verdict == findings.INCONCLUSIVE, found
        assert f"power {findings.power(6, 6):.2f}" in found.evidence
        assert "below 0.5" in found.evidence


def test_a_significant_test_decides_whatever_the_power() -> None:
    frame = _frame({"A": [1, 2, 3, 4, 5, 6], "B": [7, 8, 9, 10, 11, 12]})
    assert findings.power(6, 6) < findings.MIN_POWER
    # another strategy significantly better: the data contradict the claim
    assert findings.best_of("A", frame, "value", "A", ["A", "B"]).verdict == \
        findings.NOT_REPRODUCED
    assert findings.best_of("A", frame, "value", "A", ["A", "B"], lowest=True).verdict == \
        findings.REPRODUCED
    assert findings.none_differ("same", frame, "value", ["A", "B"]).verdict == \
        findings.NOT_REPRODUCED


def test_two_runs_against_two_can_never_be_significant() -> None:
    assert findings.smallest_p(2, 2) == pytest.approx(1 / 3)
    assert findings.smallest_p(5, 5, comparisons=3) == pytest.approx(6 / 252)
    assert findings.power(2, 2) == 0.0
    frame = _frame({"A": [0.0, 0.1], "B": [5.0, 6.0]})
    checks = [findings.best_of("B", frame, "value", "B", ["A", "B"]),
              # A's mean is behind, yet 2 runs cannot say it is not the best
              findings.best_of("A", frame, "value", "A", ["A", "B"]),
              findings.all_differ("all", frame, "value", ["A", "B"]),
              findings.none_differ("same", frame, "value", ["A", "B"])]
    for found in checks:
        assert found.verdict == findings.INCONCLUSIVE, found
        assert "no test can reach p < 0.05 with 2 runs against 2" in found.evidence


def test_the_power_is_the_mann_whitney_tests_and_the_same_every_time() -> None:
    # Noether's approximation for 30 against 30 at d = 0.8, alpha 0.05: 0.82
    p = float(stats.norm.cdf(findings.EFFECT_SIZE / np.sqrt(2)))
    noether = float(stats.norm.cdf(np.sqrt(12 * 30 * 30 / 60) * (p - 0.5)
                                   - stats.norm.ppf(0.975)))
    assert findings.power(30, 30) == pytest.approx(noether, abs=0.04)
    assert findings.power(30, 30) == findings.power(30, 30)
    assert findings.power(12, 30) == findings.power(30, 12)
    # more runs, more power; more comparisons (a stricter Holm level), less
    assert findings.power(10, 10) < findings.power(20, 20) < findings.power(30, 30)
    assert findings.power(30, 30, comparisons=3) < findings.power(30, 30)
    assert findings.power(5, 5, comparisons=3) < findings.MIN_POWER


def test_no_difference_is_reproduced_only_when_none_is_significant() -> None:
    same = _frame({"A": list(range(30)), "B": [v + 0.5 for v in range(30)],
                   "C": list(range(29, -1, -1))})
    assert findings.none_differ("same", same, "value", ["A", "B", "C"]).verdict == \
        findings.REPRODUCED
    apart = _frame({"A": list(range(8)), "B": list(range(100, 108))})
    assert findings.none_differ("same", apart, "value", ["A", "B"]).verdict == \
        findings.NOT_REPRODUCED


def test_a_missing_group_is_not_measured() -> None:
    frame = _frame({"A": [1, 2, 3]})
    assert findings.best_of("B", frame, "value", "B", ["A", "B"]).verdict == \
        findings.NOT_MEASURED
    with pytest.raises(ValueError, match="the winner 'D' is not among the groups"):
        findings.best_of("D", frame, "value", "D", ["A", "B"])
    assert findings.at_least("r2", float("nan"), 0.8, "R²").verdict == findings.NOT_MEASURED
    assert findings.at_least("r2", 0.9, 0.8, "R²").verdict == findings.REPRODUCED


def test_a_claim_on_three_groups_is_not_measured_while_one_has_no_runs() -> None:
    # A and B apart with every test significant, C not run yet (a suite stopped part-way):
    # C may be the winner, and its pairs would change Holm's correction of A against B
    frame = _frame({"A": list(range(8)), "B": list(range(100, 108))})
    checks = [findings.best_of("B is best", frame, "value", "B", ["A", "B", "C"]),
              findings.best_of("A is lowest", frame, "value", "A", ["A", "B", "C"],
                               lowest=True),
              findings.all_differ("all differ", frame, "value", ["A", "B", "C"]),
              findings.none_differ("none differ", frame, "value", ["A", "B", "C"])]
    for found in checks:
        assert found.verdict == findings.NOT_MEASURED, found
        assert found.evidence == ("runs of A, B only; C, which the claim compares, has "
                                  "none; so far: means A 3.5, B 103.5"), found
    # the same data on the two groups they hold decide
    assert findings.best_of("B is best", frame, "value", "B", ["A", "B"]).verdict == \
        findings.REPRODUCED
    assert findings.all_differ("all differ", frame, "value", ["A", "B"]).verdict == \
        findings.REPRODUCED
    assert findings.none_differ("none differ", frame, "value", ["A", "B"]).verdict == \
        findings.NOT_REPRODUCED
    two_missing = findings.all_differ("all", frame.iloc[:8], "value", ["A", "B", "C"])
    assert two_missing.evidence.startswith("runs of A only; B, C, which the claim "
                                           "compares, have none")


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
