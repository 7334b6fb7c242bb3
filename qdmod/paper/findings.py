"""The paper's findings, each checked against the suite's results.

Every check returns a :class:`Finding`: the paper's claim, a verdict
("reproduced", "not significant", "not reproduced" or "not measured") and the numbers
behind it. A claim that one strategy is better is reproduced when its mean is the
highest *and* every pairwise Mann-Whitney U test against it is significant after Holm
correction (alpha 0.05); "not significant" when the mean is highest but a test is not;
"too few runs" when the repetitions are too few for any test to reach significance
(see :func:`smallest_p`), whatever the data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from qdmod.analysis.statistics import pairwise_mannwhitney

REPRODUCED, NOT_SIGNIFICANT, NOT_REPRODUCED, NOT_MEASURED, TOO_FEW_RUNS = (
    "reproduced", "not significant", "not reproduced", "not measured", "too few runs")
#: Every verdict a finding can have.
VERDICTS = (REPRODUCED, NOT_SIGNIFICANT, NOT_REPRODUCED, NOT_MEASURED, TOO_FEW_RUNS)
ALPHA = 0.05


def smallest_p(n_a: int, n_b: int, comparisons: int = 1) -> float:
    """The smallest Holm-corrected two-sided Mann-Whitney U p-value two samples can reach.

    The samples are of sizes ``n_a`` and ``n_b`` (exact test, no ties), and the p-value is
    Holm-corrected among ``comparisons`` tests.

    Below ``alpha`` or not, it says whether a test can detect a difference at all: two
    runs against two can never give p < 0.05 (the smallest p is 1/3).
    """
    if n_a < 1 or n_b < 1:
        return 1.0
    return min(1.0, comparisons * 2.0 / math.comb(n_a + n_b, n_a))


@dataclass(frozen=True)
class Finding:
    """One of the paper's claims and whether this suite's results agree.

    Attributes
    ----------
    claim : str
    verdict : str
        One of :data:`VERDICTS`.
    evidence : str
        The numbers: means per group and Holm-corrected p-values.
    """

    claim: str
    verdict: str
    evidence: str


def _means(frame: pd.DataFrame, column: str, groups: Sequence[str]) -> dict[str, float]:
    return {g: float(np.nanmean(frame.loc[frame["group"] == g, column]))
            if (frame["group"] == g).any() else np.nan for g in groups}


def _samples(frame: pd.DataFrame, column: str, groups: Sequence[str]) -> dict[str, np.ndarray]:
    return {g: frame.loc[frame["group"] == g, column].to_numpy(np.float64) for g in groups}


def _means_text(means: dict[str, float]) -> str:
    return ", ".join(f"{g} {v:.4g}" for g, v in means.items())


def _p_text(tests: pd.DataFrame) -> str:
    return ", ".join(f"p({r.a}-{r.b}) = {r.p_holm:.3g}" for r in tests.itertuples())


def _powered(tests: pd.DataFrame, pairs: pd.DataFrame) -> bool:
    """Whether every test in ``pairs`` could reach significance among all ``tests``."""
    m = int(tests["p"].notna().sum())
    return all(smallest_p(int(n_a), int(n_b), m) < ALPHA
               for n_a, n_b in zip(pairs["n_a"], pairs["n_b"], strict=True))


def best_of(claim: str, frame: pd.DataFrame, column: str, winner: str,
            groups: Sequence[str], lowest: bool = False) -> Finding:
    """Checks that ``winner`` has the highest (or ``lowest``) mean of ``column``.

    Parameters
    ----------
    claim : str
    frame : pandas.DataFrame
        One row per run, with a ``group`` column and ``column``.
    column : str
    winner : str
        The group the paper found best.
    groups : sequence of str
        All groups compared (``winner`` among them).
    lowest : bool
        The claim is about the lowest mean instead.
    """
    present = [g for g in groups if (frame["group"] == g).any()]
    if winner not in present or len(present) < 2:
        return Finding(claim, NOT_MEASURED, f"runs of {', '.join(present) or 'none'} only")
    means = _means(frame, column, present)
    sign = -1.0 if lowest else 1.0
    others = [g for g in present if g != winner]
    ahead = all(sign * means[winner] > sign * means[g] for g in others)
    tests = pairwise_mannwhitney(_samples(frame, column, present))
    against = tests[(tests["a"] == winner) | (tests["b"] == winner)]
    evidence = f"means: {_means_text(means)}; Holm: {_p_text(against)}"
    if not ahead:
        return Finding(claim, NOT_REPRODUCED, evidence)
    if not _powered(tests, against):
        return Finding(claim, TOO_FEW_RUNS, evidence + " (mean highest, as in the paper)")
    verdict = REPRODUCED if bool(against["significant"].all()) else NOT_SIGNIFICANT
    return Finding(claim, verdict, evidence)


def all_differ(claim: str, frame: pd.DataFrame, column: str,
               groups: Sequence[str]) -> Finding:
    """Checks that every pair of groups differs significantly in ``column``."""
    present = [g for g in groups if (frame["group"] == g).any()]
    if len(present) < 2:
        return Finding(claim, NOT_MEASURED, f"runs of {', '.join(present) or 'none'} only")
    tests = pairwise_mannwhitney(_samples(frame, column, present))
    evidence = f"means: {_means_text(_means(frame, column, present))}; Holm: {_p_text(tests)}"
    if not _powered(tests, tests):
        return Finding(claim, TOO_FEW_RUNS, evidence)
    return Finding(claim, REPRODUCED if bool(tests["significant"].all()) else NOT_SIGNIFICANT,
                   evidence)


def none_differ(claim: str, frame: pd.DataFrame, column: str,
                groups: Sequence[str]) -> Finding:
    """Checks that no pair of groups differs significantly in ``column``.

    Absence of a difference is only evidence when a difference could have been
    detected: with too few runs the verdict is "too few runs". Even then, with few
    repetitions the tests have little power; the evidence line gives the sample sizes.
    """
    present = [g for g in groups if (frame["group"] == g).any()]
    if len(present) < 2:
        return Finding(claim, NOT_MEASURED, f"runs of {', '.join(present) or 'none'} only")
    tests = pairwise_mannwhitney(_samples(frame, column, present))
    sizes = ", ".join(f"{g} n={int((frame['group'] == g).sum())}" for g in present)
    evidence = (f"means: {_means_text(_means(frame, column, present))}; "
                f"Holm: {_p_text(tests)}; {sizes}")
    if not _powered(tests, tests):
        return Finding(claim, TOO_FEW_RUNS, evidence)
    return Finding(claim, NOT_REPRODUCED if bool(tests["significant"].any()) else REPRODUCED,
                   evidence)


def at_least(claim: str, value: float, threshold: float, what: str) -> Finding:
    """Checks ``value >= threshold`` (e.g. a model's R² or a coverage)."""
    if not np.isfinite(value):
        return Finding(claim, NOT_MEASURED, f"{what} could not be computed")
    verdict = REPRODUCED if value >= threshold else NOT_REPRODUCED
    return Finding(claim, verdict, f"{what} = {value:.4g} (criterion: >= {threshold:g})")
