"""Statistics of the paper: significance tests, confidence intervals and a linear model.

Pairwise Mann-Whitney U tests with Holm correction, confidence intervals over
repetitions, and the linear model that predicts a run's maximum fitness from the QD
metrics of its ancestry, in the specifications the paper's wording leaves open
(:data:`FITNESS_MODELS`; :data:`PAPER_MODEL` is the one it supports best).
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
        half_width: np.ndarray = self.high - self.mean
        return half_width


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


#: The regressors a fitness model can use: name -> (the column it reads, its label,
#: whether it is the column's logarithm). The column is named by the arguments of
#: :func:`fit_fitness_model` (``coverage``, ``qd_score``, ``evaluations``).
MODEL_TERMS: dict[str, tuple[str, str, bool]] = {
    "log_ancestry_coverage": ("coverage", "log(coverage)", True),
    "ancestry_qd_score": ("qd_score", "qd_score", False),
    "log_ancestry_qd_score": ("qd_score", "log(qd_score)", True),
    "log_evaluations": ("evaluations", "log(evaluations)", True),
}


@dataclass(frozen=True)
class ModelSpec:
    """One specification of the linear model of a run's maximum fitness.

    Attributes
    ----------
    terms : tuple of str
        The regressors besides the intercept, names of :data:`MODEL_TERMS`.
    final_only : bool
        Fitted on each run's last evaluation count only, instead of on every run and
        evaluation count.
    """

    terms: tuple[str, ...]
    final_only: bool = False

    @property
    def formula(self) -> str:
        """The model as a formula, e.g. ``max_fitness ~ log(coverage) + qd_score``."""
        return "max_fitness ~ " + " + ".join(MODEL_TERMS[t][1] for t in self.terms)

    @property
    def points(self) -> str:
        """The observations it is fitted on, in words."""
        return ("each run's last evaluation count" if self.final_only
                else "every run × evaluation count")


#: The specification the paper's wording supports best: "The linear model predicts
#: maximum obtained fitness based on logarithmic coverage and QD-score, both from
#: ancestry" ("logarithmic" qualifies coverage), its estimate drawn over generations
#: beside the fitness curves (so fitted on every run and evaluation count).
PAPER_MODEL = ModelSpec(("log_ancestry_coverage", "ancestry_qd_score"))

#: Every specification :func:`fit_fitness_models` fits: the paper's reading first, then
#: the readings its wording leaves open (both logged; final points only) and a
#: baseline (time alone: how much of the maximum fitness the evaluation count explains
#: without any ancestry metric).
FITNESS_MODELS = (
    PAPER_MODEL,
    ModelSpec(("log_ancestry_coverage", "log_ancestry_qd_score")),
    ModelSpec(("log_evaluations",)),
    ModelSpec(("log_ancestry_coverage", "ancestry_qd_score"), final_only=True),
    ModelSpec(("log_ancestry_coverage", "log_ancestry_qd_score"), final_only=True),
)


@dataclass(frozen=True)
class FitnessModel:
    """A fitted linear model of maximum fitness, by default :data:`PAPER_MODEL`.

    The ancestry coverage is that of the reachable cells by default.

    Attributes
    ----------
    params : pandas.Series
        Coefficients: ``const`` and one per term of ``spec`` (for :data:`PAPER_MODEL`
        ``log_ancestry_coverage`` and ``ancestry_qd_score``).
    bse, pvalues : pandas.Series
        Their standard errors and two-sided t-test p-values.
    rsquared : float
        Coefficient of determination of the fit (the paper reports 0.9084).
    observed, predicted : numpy.ndarray
        Target and fitted values of the rows used.
    rows : numpy.ndarray
        Positions (in the input table) of the rows used: those with finite values,
        positive where a logarithm is taken (and each run's last, for a final-only
        specification).
    spec : ModelSpec
        The specification fitted.
    rsquared_adj : float
        R² adjusted for the number of terms.
    """

    params: pd.Series
    bse: pd.Series
    pvalues: pd.Series
    rsquared: float
    observed: np.ndarray
    predicted: np.ndarray
    rows: np.ndarray
    spec: ModelSpec = PAPER_MODEL
    rsquared_adj: float = np.nan

    @property
    def n(self) -> int:
        """Number of observations of the fit."""
        return len(self.observed)

    def predict(self, coverage: np.ndarray, qd_score: np.ndarray,
                evaluations: np.ndarray | None = None) -> np.ndarray:
        """Predicted maximum fitness at ancestry coverages and QD-scores (and evaluations).

        Values whose logarithm the model takes and that are not positive give NaN.
        ``evaluations`` is needed only by a specification that uses them.
        """
        raw = {"coverage": coverage, "qd_score": qd_score, "evaluations": evaluations}
        out = np.full(np.shape(coverage), float(self.params["const"]))
        for term in self.spec.terms:
            values = raw[MODEL_TERMS[term][0]]
            if values is None:
                raise ValueError(f"the model {self.spec.formula} needs evaluations")
            out = out + self.params[term] * _regressor(values, MODEL_TERMS[term][2])
        return out


def _regressor(values: np.ndarray | pd.Series, log: bool) -> np.ndarray:
    """A term's values: the column itself, or its logarithm (NaN where not positive)."""
    values = np.asarray(values, dtype=np.float64)
    if not log:
        return values
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(values > 0, np.log(values), np.nan)


def _check_columns(data: pd.DataFrame, specs: Sequence[ModelSpec], target: str,
                   columns: dict[str, str], run: str) -> None:
    """Refuses a table without a column one of ``specs`` reads, naming them."""
    needed = [target, *(columns[MODEL_TERMS[t][0]] for spec in specs for t in spec.terms)]
    if any(spec.final_only for spec in specs):
        needed += [columns["evaluations"], run]
    missing = [c for c in dict.fromkeys(needed) if c not in data]
    if missing:
        formulas = ", ".join(dict.fromkeys(f"{s.formula} ({s.points})" for s in specs))
        raise ValueError(f"the fitness model {formulas} needs the columns {missing}")


def _last_of_each_run(data: pd.DataFrame, evaluations: str, run: str) -> np.ndarray:
    """Whether each row is its run's last evaluation count in ``data``."""
    last = data.groupby(run)[evaluations].transform("max")
    return (data[evaluations] == last).to_numpy()


def _design(data: pd.DataFrame, spec: ModelSpec, columns: dict[str, str]) -> pd.DataFrame:
    """The regressors of ``spec`` over ``data`` (NaN where a logarithm is undefined)."""
    return pd.DataFrame({term: _regressor(data[columns[MODEL_TERMS[term][0]]],
                                          MODEL_TERMS[term][2])
                         for term in spec.terms}, index=data.index)


def _usable(data: pd.DataFrame, specs: Sequence[ModelSpec], target: str,
            columns: dict[str, str]) -> np.ndarray:
    """Rows with a finite target and finite regressors of every one of ``specs``."""
    usable: np.ndarray = np.isfinite(data[target].to_numpy(np.float64))
    for spec in specs:
        usable &= np.isfinite(_design(data, spec, columns).to_numpy(np.float64)).all(axis=1)
    return usable


def _fit(data: pd.DataFrame, spec: ModelSpec, target: str, columns: dict[str, str],
         usable: np.ndarray, run: str) -> FitnessModel:
    """Ordinary least squares of ``spec`` on the ``usable`` rows of ``data``."""
    if spec.final_only:
        usable = usable & _last_of_each_run(data, columns["evaluations"], run)
    rows = np.flatnonzero(usable)
    needed = len(spec.terms) + 2
    if len(rows) < needed:
        raise ValueError(
            f"the fitness model {spec.formula} ({spec.points}) needs at least {needed} rows "
            f"with finite values (positive ancestry coverage, and positive where a "
            f"logarithm is taken), got {len(rows)}"
        )
    exog = _design(data.iloc[rows], spec, columns)
    y = data[target].to_numpy(np.float64)[rows]
    fit = OLS(y, add_constant(exog, has_constant="add")).fit()
    return FitnessModel(
        params=fit.params, bse=fit.bse, pvalues=fit.pvalues,
        rsquared=float(fit.rsquared), observed=y,
        predicted=np.asarray(fit.fittedvalues, dtype=np.float64), rows=rows, spec=spec,
        rsquared_adj=float(fit.rsquared_adj),
    )


def fit_fitness_model(
    data: pd.DataFrame,
    target: str = "max_fitness",
    coverage: str = "ancestry_coverage_reachable",
    qd_score: str = "ancestry_qd_score",
    spec: ModelSpec = PAPER_MODEL,
    evaluations: str = "evaluations",
    run: str = "run",
) -> FitnessModel:
    """Ordinary least squares of maximum fitness on ancestry metrics, as ``spec`` says.

    By default :data:`PAPER_MODEL`, ``max_fitness ~ 1 + log(coverage) + qd_score``
    over every row.

    Parameters
    ----------
    data : pandas.DataFrame
        One observation per row, e.g. a run's population means at one evaluation
        count (as :func:`qdmod.analysis.runs.ancestry_table` returns).
    target, coverage, qd_score : str
        The columns of the maximum fitness, the ancestry coverage (of the reachable
        cells by default) and the ancestry QD-score.
    spec : ModelSpec
        The specification (:data:`FITNESS_MODELS` lists the variants).
    evaluations, run : str
        The columns of the evaluation count and of the run, read by specifications
        that use the evaluation count or final points only.

    Returns
    -------
    FitnessModel

    Raises
    ------
    ValueError
        Fewer usable rows than the coefficients plus one (the paper's model: 4), or
        a column the specification reads is missing.
    """
    columns = {"coverage": coverage, "qd_score": qd_score, "evaluations": evaluations}
    _check_columns(data, [spec, PAPER_MODEL], target, columns, run)
    usable = _usable(data, [spec], target, columns)
    usable &= np.isfinite(_regressor(data[coverage], log=True))  # as the paper's model
    return _fit(data, spec, target, columns, usable, run)


#: Columns of :func:`fit_fitness_models`'s table, in order.
MODEL_COLUMNS = ("specification", "points", "n", "rsquared", "rsquared_adj",
                 "paper_reading", "note")


def fit_fitness_models(
    data: pd.DataFrame,
    target: str = "max_fitness",
    coverage: str = "ancestry_coverage_reachable",
    qd_score: str = "ancestry_qd_score",
    specs: Sequence[ModelSpec] = FITNESS_MODELS,
    evaluations: str = "evaluations",
    run: str = "run",
) -> pd.DataFrame:
    """Every specification of the fitness model fitted on the same observations.

    The rows are those every specification can use (finite values, positive ancestry
    coverage, QD-score and evaluation count where a specification takes their
    logarithm), so that the R² values compare; final-points specifications keep each
    run's last evaluation count among them.

    Parameters
    ----------
    data : pandas.DataFrame
        As for :func:`fit_fitness_model`.
    target, coverage, qd_score, evaluations, run : str
        The columns, as for :func:`fit_fitness_model`.
    specs : sequence of ModelSpec
        Default :data:`FITNESS_MODELS`.

    Returns
    -------
    pandas.DataFrame
        One row per specification, columns :data:`MODEL_COLUMNS`: its formula, the
        points it is fitted on, ``n``, ``rsquared``, ``rsquared_adj``, whether it is
        :data:`PAPER_MODEL` (``paper_reading``) and ``note``, why it could not be
        fitted (NaN R² then), else empty.

    Raises
    ------
    ValueError
        A column one of ``specs`` reads is missing.
    """
    columns = {"coverage": coverage, "qd_score": qd_score, "evaluations": evaluations}
    _check_columns(data, specs, target, columns, run)
    usable = _usable(data, specs, target, columns)
    rows = []
    for spec in specs:
        row: dict[str, object] = {"specification": spec.formula, "points": spec.points,
                                  "paper_reading": spec == PAPER_MODEL}
        try:
            model = _fit(data, spec, target, columns, usable, run)
            row.update(n=model.n, rsquared=model.rsquared, rsquared_adj=model.rsquared_adj,
                       note="")
        except ValueError as exc:
            row.update(n=0, rsquared=np.nan, rsquared_adj=np.nan, note=str(exc))
        rows.append(row)
    return pd.DataFrame(rows, columns=list(MODEL_COLUMNS))


__all__ = [
    "FITNESS_MODELS",
    "MODEL_COLUMNS",
    "MODEL_TERMS",
    "PAPER_MODEL",
    "TEST_COLUMNS",
    "FitnessModel",
    "MeanCI",
    "ModelSpec",
    "fit_fitness_model",
    "fit_fitness_models",
    "holm",
    "mean_ci",
    "pairwise_mannwhitney",
]
