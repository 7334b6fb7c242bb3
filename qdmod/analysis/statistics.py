"""Statistics of the paper: significance tests, confidence intervals and a linear model.

Pairwise Mann-Whitney U tests with Holm correction, confidence intervals over
repetitions, and the linear model that predicts a run's maximum fitness from the QD
metrics of its ancestry.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy import stats

from qdmod.optional import optional_import

with optional_import("statsmodels", extra="analysis", purpose="qdmod.analysis (statistics)"):
    from statsmodels.regression.linear_model import OLS
    from statsmodels.stats.multitest import multipletests
    from statsmodels.tools.tools import add_constant

#: Columns of :func:`pairwise_mannwhitney`'s table, in order.
TEST_COLUMNS = ("a", "b", "n_a", "n_b", "U", "p", "p_holm", "significant")


def pairwise_mannwhitney(
    samples: Mapping[str, Sequence[float] | np.ndarray],
    alpha: float = 0.05,
) -> pd.DataFrame:
    """Two-sided Mann-Whitney U test between every pair of samples, Holm-corrected.

    Parameters
    ----------
    samples : mapping of str to array-like
        One sample per strategy (e.g. the final best fitness of each repetition).
        NaN values are left out.
    alpha : float
        Family-wise error rate of the Holm step-down procedure.

    Returns
    -------
    pandas.DataFrame
        One row per pair ``(a, b)`` in the mapping's order, columns
        :data:`TEST_COLUMNS`: the sample sizes, ``U`` (the statistic of ``a``, as
        ``scipy.stats.mannwhitneyu`` reports it), the raw two-sided ``p``, the
        Holm-corrected ``p_holm`` and whether ``p_holm < alpha``. Pairs with an empty
        sample get NaN values and take no part in the correction. No pairs (fewer than
        two samples): an empty table with these columns.
    """
    clean = {name: _finite(values) for name, values in samples.items()}
    rows = []
    for a, b in itertools.combinations(clean, 2):
        x, y = clean[a], clean[b]
        if len(x) and len(y):
            result = stats.mannwhitneyu(x, y, alternative="two-sided")
            u, p = float(result.statistic), float(result.pvalue)
        else:
            u = p = np.nan
        rows.append({"a": a, "b": b, "n_a": len(x), "n_b": len(y), "U": u, "p": p})
    table = pd.DataFrame(rows, columns=list(TEST_COLUMNS[:6]))
    table["p_holm"] = holm(table["p"].to_numpy(np.float64), alpha)
    table["significant"] = table["p_holm"] < alpha
    return table


def holm(p_values: np.ndarray, alpha: float = 0.05) -> np.ndarray:
    """Holm-corrected p-values (statsmodels' ``multipletests(method="holm")``).

    NaN entries stay NaN and do not count among the tests.
    """
    p_values = np.asarray(p_values, dtype=np.float64)
    out = np.full(p_values.shape, np.nan)
    tested = np.isfinite(p_values)
    if tested.any():
        out[tested] = multipletests(p_values[tested], alpha=alpha, method="holm")[1]
    return out


def _finite(values: Sequence[float] | np.ndarray) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).ravel()
    return array[np.isfinite(array)]


class MeanCI(NamedTuple):
    """A mean with its confidence interval, as arrays of the same shape.

    Attributes
    ----------
    mean, low, high : numpy.ndarray
        The mean and the interval's bounds (NaN where fewer than two values).
    n : numpy.ndarray
        Number of (non-NaN) values behind each mean.
    """

    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n: np.ndarray

    @property
    def half_width(self) -> np.ndarray:
        """``high - mean``."""
        return self.high - self.mean


def mean_ci(values: Sequence[float] | np.ndarray, confidence: float = 0.95,
            axis: int = 0) -> MeanCI:
    """Mean and t-based confidence interval of the mean over repetitions.

    ``mean +- t_{(1 + confidence) / 2, n - 1} * s / sqrt(n)`` with ``s`` the sample
    standard deviation (``ddof=1``). NaN values are left out, column by column, so
    curves of runs of different lengths can be stacked with NaN padding.

    Parameters
    ----------
    values : array-like
        Repetitions along ``axis``: a 1-D sample, or ``(runs, times)`` for curves.
    confidence : float
        Coverage of the interval, in (0, 1).
    axis : int
        The axis of the repetitions.

    Returns
    -------
    MeanCI
        Arrays over the remaining axes (0-d for a 1-D sample).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    array = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(array)
    n = finite.sum(axis=axis)
    total = np.where(finite, array, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
        deviations = np.where(finite, array - np.expand_dims(mean, axis), 0.0)
        variance = (deviations**2).sum(axis=axis) / (n - 1)
        half = stats.t.ppf(0.5 + confidence / 2.0, n - 1) * np.sqrt(variance / n)
    half = np.where(n > 1, half, np.nan)
    return MeanCI(mean=mean, low=mean - half, high=mean + half, n=n)


@dataclass(frozen=True)
class FitnessModel:
    """The linear model ``max_fitness ~ 1 + log(ancestry coverage) + ancestry QD-score``.

    The ancestry coverage is that of the reachable cells by default.

    Attributes
    ----------
    params : pandas.Series
        Coefficients ``const``, ``log_ancestry_coverage``, ``ancestry_qd_score``.
    bse, pvalues : pandas.Series
        Their standard errors and two-sided t-test p-values.
    rsquared : float
        Coefficient of determination of the fit (the paper reports 0.9084).
    observed, predicted : numpy.ndarray
        Target and fitted values of the rows used.
    rows : numpy.ndarray
        Positions (in the input table) of the rows used: those with a positive
        coverage and finite values.
    """

    params: pd.Series
    bse: pd.Series
    pvalues: pd.Series
    rsquared: float
    observed: np.ndarray
    predicted: np.ndarray
    rows: np.ndarray

    @property
    def n(self) -> int:
        """Number of observations of the fit."""
        return len(self.observed)

    def predict(self, coverage: np.ndarray, qd_score: np.ndarray) -> np.ndarray:
        """Predicted maximum fitness at ancestry coverages and QD-scores.

        Non-positive coverages give NaN (their logarithm is undefined).
        """
        coverage = np.asarray(coverage, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            log_coverage = np.where(coverage > 0, np.log(coverage), np.nan)
        p = self.params
        return (p["const"] + p["log_ancestry_coverage"] * log_coverage
                + p["ancestry_qd_score"] * np.asarray(qd_score, dtype=np.float64))


def fit_fitness_model(
    data: pd.DataFrame,
    target: str = "max_fitness",
    coverage: str = "ancestry_coverage_reachable",
    qd_score: str = "ancestry_qd_score",
) -> FitnessModel:
    """Ordinary least squares of maximum fitness on log ancestry coverage and QD-score.

    Parameters
    ----------
    data : pandas.DataFrame
        One observation per row, e.g. a run's population means at one evaluation
        count (as :func:`qdmod.analysis.runs.ancestry_table` returns).
    target, coverage, qd_score : str
        The columns of the maximum fitness, the ancestry coverage (of the reachable
        cells by default) and the ancestry QD-score.

    Returns
    -------
    FitnessModel

    Raises
    ------
    ValueError
        Fewer than four usable rows (three coefficients leave no residual).
    """
    y = data[target].to_numpy(np.float64)
    c = data[coverage].to_numpy(np.float64)
    q = data[qd_score].to_numpy(np.float64)
    usable = np.isfinite(y) & np.isfinite(c) & (c > 0) & np.isfinite(q)
    rows = np.flatnonzero(usable)
    if len(rows) < 4:
        raise ValueError(
            f"the fitness model needs at least 4 rows with positive ancestry coverage, "
            f"got {len(rows)}"
        )
    exog = pd.DataFrame({"log_ancestry_coverage": np.log(c[rows]),
                         "ancestry_qd_score": q[rows]})
    fit = OLS(y[rows], add_constant(exog, has_constant="add")).fit()
    return FitnessModel(
        params=fit.params, bse=fit.bse, pvalues=fit.pvalues,
        rsquared=float(fit.rsquared), observed=y[rows],
        predicted=np.asarray(fit.fittedvalues, dtype=np.float64), rows=rows,
    )


__all__ = [
    "TEST_COLUMNS",
    "FitnessModel",
    "MeanCI",
    "fit_fitness_model",
    "holm",
    "mean_ci",
    "pairwise_mannwhitney",
]
