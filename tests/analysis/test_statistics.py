"""Statistics: Holm-corrected Mann-Whitney U tests, confidence intervals, the fitness model."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from qdmod.analysis.statistics import (
    FITNESS_MODELS,
    MODEL_COLUMNS,
    PAPER_MODEL,
    TEST_COLUMNS,
    fit_fitness_model,
    fit_fitness_models,
    holm,
    mean_ci,
    pairwise_mannwhitney,
)


def holm_by_hand(p: list[float]) -> list[float]:
    """Holm's step-down adjustment, written out: sort ascending, multiply the i-th
    smallest (0-based) by m - i, carry the running maximum, cap at 1, unsort."""
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (m - rank) * p[i])
        adjusted[i] = min(1.0, running)
    return adjusted


def exact_two_sided_p(x: list[float], y: list[float]) -> float:
    """Exact two-sided Mann-Whitney p-value by enumerating every relabelling (no ties).

    Under the null hypothesis each choice of which len(x) of the pooled values belong
    to the first sample is equally likely; U counts pairs (a, b) with a > b.
    """
    pooled = x + y

    def u(first: tuple[float, ...], second: list[float]) -> int:
        return sum(a > b for a in first for b in second)

    observed = u(tuple(x), y)
    mean = len(x) * len(y) / 2
    extreme, total = 0, 0
    for chosen in itertools.combinations(range(len(pooled)), len(x)):
        first = tuple(pooled[i] for i in chosen)
        second = [pooled[i] for i in range(len(pooled)) if i not in chosen]
        total += 1
        extreme += abs(u(first, second) - mean) >= abs(observed - mean)
    return extreme / total


def test_holm_corrected_p_values_match_the_step_down_formula_on_random_data() -> None:
    rng = np.random.default_rng(7)
    samples = {
        "single": rng.normal(0.0, 1.0, 12),
        "multi": rng.normal(0.6, 1.0, 10),
        "map": rng.normal(1.5, 1.0, 11),
        "other": np.round(rng.normal(0.2, 1.0, 9), 1),  # with ties
    }
    table = pairwise_mannwhitney(samples)
    assert tuple(table.columns) == TEST_COLUMNS
    pairs = list(itertools.combinations(samples, 2))
    assert list(zip(table["a"], table["b"], strict=True)) == pairs
    raw = [stats.mannwhitneyu(samples[a], samples[b], alternative="two-sided")
           for a, b in pairs]
    np.testing.assert_allclose(table["p"], [r.pvalue for r in raw], rtol=0, atol=0)
    np.testing.assert_allclose(table["U"], [r.statistic for r in raw])
    expected = holm_by_hand([r.pvalue for r in raw])
    np.testing.assert_allclose(table["p_holm"], expected, rtol=1e-12)
    assert (table["significant"] == (np.array(expected) < 0.05)).all()
    assert table["n_a"].tolist() == [len(samples[a]) for a, _ in pairs]


def test_holm_corrected_p_values_of_a_fixed_data_set_derived_by_hand() -> None:
    # Five values per group, no ties, so the exact null distribution of U applies:
    # each of the C(10, 5) = 252 ways to split the pooled values is equally likely.
    a = [1.0, 2.0, 3.0, 4.0, 5.0]
    b = [6.0, 7.0, 8.0, 9.0, 10.0]
    c = [0.5, 5.5, 6.5, 11.0, 12.0]
    # a vs b: complete separation, U_a = 0; only the observed split and its mirror
    # image are this extreme: p = 2 / 252.
    # a vs c: U_a = 5 (every a beats only c = 0.5). The number of splits with U <= 5
    # is the number of partitions of 0..5 into at most 5 parts of at most 5:
    # 1 + 1 + 2 + 3 + 5 + 7 = 19, so p = 2 * 19 / 252 = 38 / 252.
    # b vs c: U_b = 5 + 5 + 4 = 14 (b beats 0.5 and 5.5 always, 6.5 four times),
    # U_c = 11. The distribution of U is symmetric about 12.5 with 20 splits at U = 12
    # and 20 at U = 13, so P(U <= 11) = (252 - 40) / 2 / 252 and p = 212 / 252.
    p_ab, p_ac, p_bc = 2 / 252, 38 / 252, 212 / 252
    assert exact_two_sided_p(a, b) == pytest.approx(p_ab, abs=1e-15)
    assert exact_two_sided_p(a, c) == pytest.approx(p_ac, abs=1e-15)
    assert exact_two_sided_p(b, c) == pytest.approx(p_bc, abs=1e-15)
    table = pairwise_mannwhitney({"a": a, "b": b, "c": c})
    np.testing.assert_allclose(table["p"], [p_ab, p_ac, p_bc], rtol=1e-12)
    assert table["U"].tolist() == [0.0, 5.0, 14.0]
    # Holm, m = 3: 3 * 2/252 = 6/252; max(6/252, 2 * 38/252) = 76/252;
    # max(76/252, 1 * 212/252) = 212/252.
    np.testing.assert_allclose(table["p_holm"], [6 / 252, 76 / 252, 212 / 252], rtol=1e-12)
    assert table["significant"].tolist() == [True, False, False]


def test_pairs_with_an_empty_sample_are_left_out_of_the_correction() -> None:
    table = pairwise_mannwhitney({"a": [1, 2, 3, 4, 5], "b": [6, 7, 8, 9, 10],
                                  "none": [np.nan, np.nan]})
    assert table[table["b"] == "none"]["p"].isna().all()
    assert table[table["b"] == "none"]["p_holm"].isna().all()
    ab = table[(table["a"] == "a") & (table["b"] == "b")]
    assert float(ab["p_holm"].iloc[0]) == pytest.approx(2 / 252)  # one test: no correction
    assert pairwise_mannwhitney({"only": [1.0, 2.0]}).empty
    np.testing.assert_array_equal(holm(np.array([np.nan])), [np.nan])


def test_confidence_interval_of_the_mean_by_hand() -> None:
    values = [1.0, 2.0, 3.0, 4.0, 5.0]
    # mean 3, sample variance ((4 + 1 + 0 + 1 + 4) / 4) = 2.5, t_{0.975, 4} = 2.776445...
    half = 2.776445105197793 * math.sqrt(2.5 / 5)
    ci = mean_ci(values)
    assert float(ci.mean) == pytest.approx(3.0)
    assert float(ci.low) == pytest.approx(3.0 - half, rel=1e-12)
    assert float(ci.high) == pytest.approx(3.0 + half, rel=1e-12)
    assert int(ci.n) == 5
    ci90 = mean_ci(values, confidence=0.9)
    assert float(ci90.half_width) == pytest.approx(2.131846786326649 * math.sqrt(0.5))


def test_confidence_intervals_are_vectorised_over_time_and_skip_nan() -> None:
    runs = np.array([[1.0, 2.0, 5.0, np.nan],
                     [2.0, 2.0, 7.0, np.nan],
                     [3.0, np.nan, 9.0, 4.0]])
    ci = mean_ci(runs, axis=0)
    assert ci.n.tolist() == [3, 2, 3, 1]
    for t in range(3):
        column = runs[:, t][np.isfinite(runs[:, t])]
        n = len(column)
        half = stats.t.ppf(0.975, n - 1) * column.std(ddof=1) / math.sqrt(n)
        assert ci.mean[t] == pytest.approx(column.mean())
        assert ci.high[t] - ci.mean[t] == pytest.approx(half)
    assert ci.high[1] == ci.mean[1] == 2.0  # two equal values: zero width
    assert ci.mean[3] == 4.0 and np.isnan(ci.low[3])  # one run: no interval
    with pytest.raises(ValueError, match="confidence"):
        mean_ci(runs, confidence=95)


def test_fitness_model_matches_least_squares_by_hand() -> None:
    rng = np.random.default_rng(3)
    n = 40
    coverage = rng.uniform(0.01, 0.5, n)
    qd = rng.uniform(0.0, 100.0, n)
    fitness = 2.0 + 0.7 * np.log(coverage) + 0.03 * qd + rng.normal(0.0, 0.2, n)
    table = pd.DataFrame({"max_fitness": fitness, "ancestry_coverage_reachable": coverage,
                          "ancestry_qd_score": qd})
    table.loc[5, "ancestry_coverage_reachable"] = 0.0  # log undefined: left out
    table.loc[9, "max_fitness"] = np.nan
    model = fit_fitness_model(table)
    keep = np.setdiff1d(np.arange(n), [5, 9])
    assert model.rows.tolist() == keep.tolist()
    design = np.column_stack([np.ones(len(keep)), np.log(coverage[keep]), qd[keep]])
    beta, *_ = np.linalg.lstsq(design, fitness[keep], rcond=None)
    fitted = design @ beta
    residual = np.sum((fitness[keep] - fitted) ** 2)
    total = np.sum((fitness[keep] - fitness[keep].mean()) ** 2)
    assert model.rsquared == pytest.approx(1 - residual / total, rel=1e-10)
    np.testing.assert_allclose(model.params.to_numpy(), beta, rtol=1e-9)
    assert list(model.params.index) == ["const", "log_ancestry_coverage", "ancestry_qd_score"]
    np.testing.assert_allclose(model.predicted, fitted, rtol=1e-9)
    np.testing.assert_allclose(model.predict(coverage[keep], qd[keep]), fitted, rtol=1e-9)
    assert np.isnan(model.predict(np.array([0.0]), np.array([1.0]))[0])
    assert model.n == n - 2 and 0.0 < model.rsquared <= 1.0


def test_fitness_model_needs_enough_rows() -> None:
    table = pd.DataFrame({"max_fitness": [1.0, 2.0, 3.0, 4.0],
                          "ancestry_coverage_reachable": [0.1, 0.2, 0.0, 0.4],
                          "ancestry_qd_score": [1.0, 2.0, 3.0, 4.0]})
    with pytest.raises(ValueError, match="at least 4 rows"):
        fit_fitness_model(table)


def _runs_over_time(truth: str, runs: int = 12, times: int = 8, noise: float = 0.05,
                    seed: int = 5) -> pd.DataFrame:
    """Runs x evaluation counts whose maximum fitness follows the specification ``truth``.

    Coverage and QD-score vary between runs and over time independently of each other
    and of the evaluation count, so each specification predicts only its own truth well.
    """
    rng = np.random.default_rng(seed)
    n = runs * times
    frame = pd.DataFrame({
        "run": np.repeat([f"r{i}" for i in range(runs)], times),
        "evaluations": np.tile(np.arange(1, times + 1) * 1000, runs),
        "ancestry_coverage_reachable": rng.uniform(0.02, 1.0, n),
        "ancestry_qd_score": rng.uniform(1.0, 500.0, n),
    })
    c, q = frame["ancestry_coverage_reachable"], frame["ancestry_qd_score"]
    signal = {"log-coverage + qd": 1.0 + 0.8 * np.log(c) + 0.01 * q,
              "log-log": 1.0 + 0.8 * np.log(c) + 1.5 * np.log(q),
              "time": 2.0 * np.log(frame["evaluations"])}[truth]
    frame["max_fitness"] = signal + rng.normal(0.0, noise * np.std(signal), n)
    return frame


def _r2(models: pd.DataFrame) -> dict[tuple[str, str], float]:
    return {(s, p): r for s, p, r in models[["specification", "points", "rsquared"]]
            .itertuples(index=False)}


EVERY = "every run × evaluation count"
FINAL = "each run's last evaluation count"


def test_every_specification_is_listed_in_order_with_the_paper_reading_first() -> None:
    models = fit_fitness_models(_runs_over_time("log-coverage + qd"))
    assert list(models.columns) == list(MODEL_COLUMNS)
    assert models["specification"].tolist() == [
        "max_fitness ~ log(coverage) + qd_score", "max_fitness ~ log(coverage) + log(qd_score)",
        "max_fitness ~ log(evaluations)", "max_fitness ~ log(coverage) + qd_score",
        "max_fitness ~ log(coverage) + log(qd_score)"]
    assert models["points"].tolist() == [EVERY, EVERY, EVERY, FINAL, FINAL]
    assert models["paper_reading"].tolist() == [True, False, False, False, False]
    assert FITNESS_MODELS[0] == PAPER_MODEL and not PAPER_MODEL.final_only
    assert models["n"].tolist() == [96, 96, 96, 12, 12]  # the same rows; one per run
    assert (models["note"] == "").all()


@pytest.mark.parametrize(("truth", "best"), [
    ("log-coverage + qd", ("max_fitness ~ log(coverage) + qd_score", EVERY)),
    ("log-log", ("max_fitness ~ log(coverage) + log(qd_score)", EVERY)),
    ("time", ("max_fitness ~ log(evaluations)", EVERY)),
])
def test_the_true_specification_explains_its_data_best(truth, best) -> None:
    r2 = _r2(fit_fitness_models(_runs_over_time(truth)))
    every = {key: value for key, value in r2.items() if key[1] == EVERY}
    assert max(every, key=every.__getitem__) == best
    assert every[best] > 0.99  # noise is 5 % of the signal's spread
    assert all(value < 0.9 for key, value in every.items() if key != best)
    if truth != "time":  # the same model on final points fits its truth too
        assert r2[(best[0], FINAL)] > 0.95
    else:  # all runs end at the same count: ancestry explains nothing of time
        assert all(r2[(s, FINAL)] < 0.9 for s, p in r2 if p == FINAL)


def test_each_variant_is_least_squares_by_hand_on_the_shared_rows() -> None:
    table = _runs_over_time("log-log", noise=0.5)
    table.loc[3, "ancestry_qd_score"] = 0.0  # no log: left out of every variant
    table.loc[7, "ancestry_coverage_reachable"] = 0.0
    models = fit_fitness_models(table)
    keep = table.drop(index=[3, 7])
    final = keep[keep["evaluations"] == table.groupby("run")["evaluations"]
                 .transform("max").loc[keep.index]]
    by_hand = {
        0: (keep, [np.log(keep["ancestry_coverage_reachable"]), keep["ancestry_qd_score"]]),
        1: (keep, [np.log(keep["ancestry_coverage_reachable"]),
                   np.log(keep["ancestry_qd_score"])]),
        2: (keep, [np.log(keep["evaluations"])]),
        3: (final, [np.log(final["ancestry_coverage_reachable"]), final["ancestry_qd_score"]]),
    }
    for index, (rows, columns) in by_hand.items():
        design = np.column_stack([np.ones(len(rows)), *columns])
        beta, *_ = np.linalg.lstsq(design, rows["max_fitness"], rcond=None)
        residual = np.sum((rows["max_fitness"] - design @ beta) ** 2)
        total = np.sum((rows["max_fitness"] - rows["max_fitness"].mean()) ** 2)
        assert models.loc[index, "n"] == len(rows)
        assert models.loc[index, "rsquared"] == pytest.approx(1 - residual / total, rel=1e-10)
    # fit_fitness_model alone keeps the rows its specification can use: row 3 (zero
    # QD-score) for the paper's model, as before, not for the log-log one.
    assert fit_fitness_model(table).n == len(table) - 1
    log_log = fit_fitness_model(table, spec=FITNESS_MODELS[1])
    assert log_log.n == len(table) - 2 and log_log.spec == FITNESS_MODELS[1]
    assert list(log_log.params.index) == ["const", "log_ancestry_coverage",
                                          "log_ancestry_qd_score"]
    assert log_log.rsquared == pytest.approx(models.loc[1, "rsquared"], rel=1e-12)


def test_predict_follows_the_specification() -> None:
    table = _runs_over_time("time")
    model = fit_fitness_model(table, spec=FITNESS_MODELS[2])
    np.testing.assert_allclose(
        model.predict(table["ancestry_coverage_reachable"], table["ancestry_qd_score"],
                      table["evaluations"]), model.predicted, rtol=1e-9)
    with pytest.raises(ValueError, match="needs evaluations"):
        model.predict(np.array([0.5]), np.array([1.0]))


def test_a_variant_without_enough_rows_is_reported_not_fitted() -> None:
    table = _runs_over_time("log-coverage + qd", runs=3)  # 3 final points, 3 coefficients
    models = fit_fitness_models(table).set_index(["specification", "points"])
    final = models.loc[("max_fitness ~ log(coverage) + qd_score", FINAL)]
    assert np.isnan(final["rsquared"]) and final["n"] == 0
    assert "needs at least 4 rows" in final["note"] and "got 3" in final["note"]
    assert np.isfinite(models.loc[("max_fitness ~ log(coverage) + qd_score", EVERY),
                                  "rsquared"])
    with pytest.raises(ValueError, match="needs the columns"):
        fit_fitness_models(table.drop(columns=["run"]))
