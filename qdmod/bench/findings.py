"""The paper's findings, each checked against the suite's results.

Every check returns a :class:`Finding`: the paper's claim, a verdict
("reproduced", "not significant", "not reproduced" or "not measured") and the numbers
behind it. A claim that one strategy is better is reproduced when its mean is the
highest *and* every pairwise Mann-Whitney U test against it is significant after Holm
correction (alpha 0.05); "not significant" when the mean is highest but a test is not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from qdmod.analysis.statistics import pairwise_mannwhitney

REPRODUCED, NOT_SIGNIFICANT, NOT_REPRODUCED, NOT_MEASURED = (
    "reproduced", "not significant", "not reproduced", "not measured")


@dataclass(frozen=True)
class Finding:
    """One of the paper's claims and whether this suite's results agree.

    Attributes
    ----------
    claim : str
    verdict : str
        :data:`REPRODUCED`, :data:`NOT_SIGNIFICANT`, :data:`NOT_REPRODUCED` or
        :data:`NOT_MEASURED`.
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
    return Finding(claim, REPRODUCED if bool(tests["significant"].all()) else NOT_SIGNIFICANT,
                   evidence)


def none_differ(claim: str, frame: pd.DataFrame, column: str,
                groups: Sequence[str]) -> Finding:
    """Checks that no pair of groups differs significantly in ``column``.

    With few repetitions a test has little power, so "reproduced" here is weak
    evidence; the evidence line gives the sample sizes.
    """
    present = [g for g in groups if (frame["group"] == g).any()]
    if len(present) < 2:
        return Finding(claim, NOT_MEASURED, f"runs of {', '.join(present) or 'none'} only")
    tests = pairwise_mannwhitney(_samples(frame, column, present))
    sizes = ", ".join(f"{g} n={int((frame['group'] == g).sum())}" for g in present)
    evidence = (f"means: {_means_text(_means(frame, column, present))}; "
                f"Holm: {_p_text(tests)}; {sizes}")
    return Finding(claim, NOT_REPRODUCED if bool(tests["significant"].any()) else REPRODUCED,
                   evidence)


def at_least(claim: str, value: float, threshold: float, what: str) -> Finding:
    """Checks ``value >= threshold`` (e.g. a model's R² or a coverage)."""
    if not np.isfinite(value):
        return Finding(claim, NOT_MEASURED, f"{what} could not be computed")
    verdict = REPRODUCED if value >= threshold else NOT_REPRODUCED
    return Finding(claim, verdict, f"{what} = {value:.4g} (criterion: >= {threshold:g})")
