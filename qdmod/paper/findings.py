"""The paper's findings, each checked against the suite's results.

Every check returns a :class:`Finding`: the paper's claim, a verdict (one of
:data:`VERDICTS`) and the numbers behind it. The comparisons are pairwise two-sided
Mann-Whitney U tests, Holm-corrected among all the pairs of a metric (alpha 0.05).

A significant test decides, whatever the run count: Holm's correction bounds the chance
of a false detection at any power. Where no test decides, the absence of a significant
difference only counts when the tests could have found one: each test must be able to
reach p < 0.05 at its run counts (:func:`smallest_p`) and have a power of at least
:data:`MIN_POWER` against the effect size :data:`EFFECT_SIZE` (:func:`power`);
otherwise the verdict is "inconclusive", never "not reproduced". In order:

* a claim that one strategy is best (:func:`best_of`) is **not reproduced** when another
  strategy's mean is ahead and its test against the claimed winner is significant;
  **reproduced** when the winner's mean is ahead of every other and every test against
  it is significant; **inconclusive** when a test against the winner is underpowered;
  with adequate power, **not reproduced** when another strategy's mean is ahead (the
  tests would have detected the paper's effect with probability >= 0.5 and did not),
  else **not significant** (mean ahead, a test not significant);
* a claim that every pair differs (:func:`all_differ`) is **reproduced** when every test
  is significant, else **inconclusive** when a test is underpowered, else **not
  significant**;
* a claim that no pair differs (:func:`none_differ`) is **not reproduced** when a test is
  significant, else **inconclusive** when a test is underpowered, else **reproduced**;
* a threshold (:func:`at_least`) is reproduced or not, with no test;
* a claim about strategies without runs is **not measured**: every group a claim
  compares must have runs, since a missing group may be the winner, and its pairs add
  to the Holm correction of the others (a suite stopped part-way reports what its
  present groups show so far as evidence, never as a verdict).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd
from scipy import stats

from qdmod.analysis.statistics import pairwise_mannwhitney

REPRODUCED, NOT_SIGNIFICANT, NOT_REPRODUCED, NOT_MEASURED, INCONCLUSIVE = (
    "reproduced", "not significant", "not reproduced", "not measured", "inconclusive")
#: Every verdict a finding can have.
VERDICTS = (REPRODUCED, NOT_SIGNIFICANT, NOT_REPRODUCED, NOT_MEASURED, INCONCLUSIVE)
ALPHA = 0.05
#: The effect size the power is computed for: Cohen's d = 0.8, a shift of the mean by 0.8
#: standard deviations, the "large" effect of J. Cohen, *Statistical Power Analysis for
#: the Behavioral Sciences* (2nd ed., 1988). The paper reports no means, standard
#: deviations or medians (its results are figures and significance marks), so no effect
#: size can be taken from it; it calls its differences significant at 30 runs per
#: strategy, and a large effect is what that run count detects with good power.
EFFECT_SIZE = 0.8
#: The least power at which a test that finds no difference counts as evidence.
MIN_POWER = 0.5
#: Monte-Carlo samples and seed of :func:`power` (its standard error is at most 0.008).
POWER_SAMPLES = 4000
POWER_SEED = 0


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


def power(n_a: int, n_b: int, comparisons: int = 1, effect: float = EFFECT_SIZE) -> float:
    """The power of the two-sided Mann-Whitney U test of two samples of these sizes.

    The probability that the test (as :func:`~qdmod.analysis.statistics.pairwise_mannwhitney`
    runs it) gives p < ``ALPHA / comparisons`` when one sample is normal and the other
    the same normal shifted by ``effect`` standard deviations (Cohen's d). The level is
    Holm's strictest, that of its first step, so the result is a lower bound of the power
    under Holm's correction among ``comparisons`` tests. Estimated by a seeded
    Monte-Carlo (:data:`POWER_SAMPLES` draws, :data:`POWER_SEED`): the same answer every
    time.

    Examples: 0 for 2 runs against 2 (p < 0.05 is out of reach); about 0.84 for 30 against
    30 and 0.70 among three comparisons (the paper's 30 runs of three strategies).
    """
    if n_a < 1 or n_b < 1 or smallest_p(n_a, n_b, comparisons) >= ALPHA:
        return 0.0
    small, large = sorted((int(n_a), int(n_b)))
    return _power(small, large, int(comparisons), float(effect))


@lru_cache(maxsize=256)
def _power(n_a: int, n_b: int, comparisons: int, effect: float) -> float:
    rng = np.random.default_rng(POWER_SEED)
    x = rng.standard_normal((POWER_SAMPLES, n_a))
    y = rng.standard_normal((POWER_SAMPLES, n_b)) + effect
    p = stats.mannwhitneyu(x, y, alternative="two-sided", axis=1).pvalue
    return float(np.mean(p < ALPHA / comparisons))


@dataclass(frozen=True)
class Finding:
    """One of the paper's claims and whether this suite's results agree.

    Attributes
    ----------
    claim : str
    verdict : str
        One of :data:`VERDICTS`.
    evidence : str
        The numbers: means per group, Holm-corrected p-values and the tests' power.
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


@dataclass(frozen=True)
class _Power:
    """Whether the tests of ``pairs`` could detect the paper's effect, and the words why."""

    adequate: bool
    text: str


def _power_of(tests: pd.DataFrame, pairs: pd.DataFrame) -> _Power:
    """The lowest power among ``pairs`` (Holm among all ``tests``), and whether it suffices."""
    m = max(1, int(tests["p"].notna().sum()))
    sizes = list(zip(pairs["n_a"].astype(int), pairs["n_b"].astype(int), strict=True))
    if not sizes:
        return _Power(False, "no test")
    if any(smallest_p(n_a, n_b, m) >= ALPHA for n_a, n_b in sizes):
        n_a, n_b = max(sizes, key=lambda s: smallest_p(s[0], s[1], m))
        return _Power(False, f"no test can reach p < {ALPHA:g} with {n_a} runs against "
                             f"{n_b} (smallest Holm p {smallest_p(n_a, n_b, m):.3g})")
    lowest = min(power(n_a, n_b, m) for n_a, n_b in sizes)
    text = (f"power {lowest:.2f} at Cohen's d = {EFFECT_SIZE:g} "
            f"(n = {', '.join(f'{a} v {b}' for a, b in sizes)})")
    if lowest < MIN_POWER:
        return _Power(False, text + f", below {MIN_POWER:g}")
    return _Power(True, text)


def _inconclusive(claim: str, evidence: str, powered: _Power) -> Finding:
    return Finding(claim, INCONCLUSIVE, f"{evidence}; {powered.text}: too few runs for a "
                                        "test that is not significant to count as evidence")


def _present(frame: pd.DataFrame, groups: Sequence[str]) -> list[str]:
    return [g for g in groups if (frame["group"] == g).any()]


def _not_measured(claim: str, present: Sequence[str], groups: Sequence[str],
                  frame: pd.DataFrame | None = None, column: str = "") -> Finding:
    """A claim on ``groups`` of which only ``present`` have runs (``frame``: their means)."""
    missing = [g for g in groups if g not in present]
    evidence = f"runs of {', '.join(present) or 'none'} only"
    if missing:
        evidence += (f"; {', '.join(missing)}, which the claim compares, "
                     f"{'has' if len(missing) == 1 else 'have'} none")
    if frame is not None and present:
        evidence += f"; so far: means {_means_text(_means(frame, column, present))}"
    return Finding(claim, NOT_MEASURED, evidence)


def _unmeasured(claim: str, frame: pd.DataFrame, column: str,
                groups: Sequence[str]) -> Finding | None:
    """"Not measured" when a group of ``groups`` has no runs (or fewer than two are given)."""
    present = _present(frame, groups)
    if len(present) < max(2, len(groups)):
        return _not_measured(claim, present, groups, frame, column)
    return None


def best_of(claim: str, frame: pd.DataFrame, column: str, winner: str,
            groups: Sequence[str], lowest: bool = False) -> Finding:
    """Checks that ``winner`` has the highest (or ``lowest``) mean of ``column``.

    The verdict follows the order of the module docstring: a significant test against
    the claim gives "not reproduced", significant tests for it "reproduced"; otherwise an
    underpowered test gives "inconclusive", and with adequate power the order of the
    means decides between "not reproduced" and "not significant".

    Parameters
    ----------
    claim : str
    frame : pandas.DataFrame
        One row per run, with a ``group`` column and ``column``.
    column : str
    winner : str
        The group the paper found best.
    groups : sequence of str
        All groups the claim compares (``winner`` among them). Each must have runs in
        ``frame``: with one missing the claim is "not measured".
    lowest : bool
        The claim is about the lowest mean instead.
    """
    if winner not in groups:
        raise ValueError(f"the winner {winner!r} is not among the groups {list(groups)}")
    unmeasured = _unmeasured(claim, frame, column, groups)
    if unmeasured is not None:
        return unmeasured
    present = list(groups)
    means = _means(frame, column, present)
    sign = -1.0 if lowest else 1.0
    tests = pairwise_mannwhitney(_samples(frame, column, present))
    against = tests[(tests["a"] == winner) | (tests["b"] == winner)]
    powered = _power_of(tests, against)
    evidence = f"means: {_means_text(means)}; Holm: {_p_text(against)}"
    rivals = [str(b if a == winner else a)
              for a, b in zip(against["a"], against["b"], strict=True)]
    ahead = [sign * means[winner] > sign * means[g] for g in rivals]
    significant = against["significant"].astype(bool).tolist()
    if any(s and not a for s, a in zip(significant, ahead, strict=True)):
        return Finding(claim, NOT_REPRODUCED, f"{evidence}; {powered.text}")
    if all(ahead) and all(significant):
        return Finding(claim, REPRODUCED, f"{evidence}; {powered.text}")
    if not powered.adequate:
        return _inconclusive(claim, evidence, powered)
    verdict = NOT_SIGNIFICANT if all(ahead) else NOT_REPRODUCED
    return Finding(claim, verdict, f"{evidence}; {powered.text}")


def all_differ(claim: str, frame: pd.DataFrame, column: str,
               groups: Sequence[str]) -> Finding:
    """Checks that every pair of groups differs significantly in ``column``.

    "Reproduced" when every test is significant; otherwise "inconclusive" when a test is
    underpowered, else "not significant". "Not measured" while a group of ``groups`` has
    no runs.
    """
    unmeasured = _unmeasured(claim, frame, column, groups)
    if unmeasured is not None:
        return unmeasured
    present = list(groups)
    tests = pairwise_mannwhitney(_samples(frame, column, present))
    powered = _power_of(tests, tests)
    evidence = f"means: {_means_text(_means(frame, column, present))}; Holm: {_p_text(tests)}"
    if bool(tests["significant"].all()):
        return Finding(claim, REPRODUCED, f"{evidence}; {powered.text}")
    if not powered.adequate:
        return _inconclusive(claim, evidence, powered)
    return Finding(claim, NOT_SIGNIFICANT, f"{evidence}; {powered.text}")


def none_differ(claim: str, frame: pd.DataFrame, column: str,
                groups: Sequence[str]) -> Finding:
    """Checks that no pair of groups differs significantly in ``column``.

    A significant test gives "not reproduced". Absence of a difference is only evidence
    when a difference could have been detected: with a test that cannot reach
    significance or whose power is below :data:`MIN_POWER` the verdict is
    "inconclusive", else "reproduced". "Not measured" while a group of ``groups`` has no
    runs.
    """
    unmeasured = _unmeasured(claim, frame, column, groups)
    if unmeasured is not None:
        return unmeasured
    present = list(groups)
    tests = pairwise_mannwhitney(_samples(frame, column, present))
    powered = _power_of(tests, tests)
    evidence = f"means: {_means_text(_means(frame, column, present))}; Holm: {_p_text(tests)}"
    if bool(tests["significant"].any()):
        return Finding(claim, NOT_REPRODUCED, f"{evidence}; {powered.text}")
    if not powered.adequate:
        return _inconclusive(claim, evidence, powered)
    return Finding(claim, REPRODUCED, f"{evidence}; {powered.text}")


def at_least(claim: str, value: float, threshold: float, what: str) -> Finding:
    """Checks ``value >= threshold`` (e.g. a model's R² or a coverage)."""
    if not np.isfinite(value):
        return Finding(claim, NOT_MEASURED, f"{what} could not be computed")
    verdict = REPRODUCED if value >= threshold else NOT_REPRODUCED
    return Finding(claim, verdict, f"{what} = {value:.4g} (criterion: >= {threshold:g})")
