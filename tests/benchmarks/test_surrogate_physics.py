"""The surrogate-against-physics study's analysis (``benchmarks/surrogate_physics.py``).

Only the analysis, on tables whose agreement is known by construction: the scoring is
PyBullet's and is exercised by the locomotion tests.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from benchmarks.surrogate_physics import conclusion, readme, selection, summarise


def _robots(noise: float, n: int = 600, seed: int = 0) -> pd.DataFrame:
    """Robots whose physics fitness is the surrogate's plus ``noise`` times a normal."""
    rng = np.random.default_rng(seed)
    surrogate = rng.uniform(0.0, 1.0, n)
    return pd.DataFrame({
        "source": np.where(np.arange(n) % 3 == 0, "elite", "random"),
        "surrogate": surrogate,
        "physics": surrogate + noise * rng.normal(size=n),
        "rect_modules": rng.integers(1, 11, n),
        "servo_modules": rng.integers(0, 10, n),
    })


def test_selection_of_identical_rankings_picks_the_physics_top() -> None:
    picked = selection(_robots(noise=0.0))
    assert picked["pairs_same_order"] == 1.0
    assert picked["top_overlap"] == 1.0
    assert picked["top_physics_median"] > picked["physics_median"]


def test_selection_of_unrelated_rankings_is_near_chance() -> None:
    frame = _robots(noise=0.0)
    frame["physics"] = np.random.default_rng(1).permutation(frame["physics"].to_numpy())
    picked = selection(frame)
    assert abs(picked["pairs_same_order"] - 0.5) < 0.05
    assert picked["top_overlap"] < 0.25  # chance is 0.1; n = 60 picked


def test_conclusion_follows_the_weakest_correlation() -> None:
    strong = conclusion(summarise(_robots(noise=0.02)))
    partial = conclusion(summarise(_robots(noise=0.35)))
    assert "much as the physics does" in strong[-2]
    assert "only partly picks" in partial[-2]
    assert "surrogate-evolved elites" in partial[0]


def test_summary_splits_sources_and_bands_and_the_readme_shows_them() -> None:
    frame = _robots(noise=0.2)
    frame.loc[3, "physics"] = np.nan  # a robot the physics could not score
    summary = {**summarise(frame), "planned": len(frame)}
    assert summary["scored"] == len(frame) - 1
    assert set(summary["by_source"]) == {"elite", "random"}
    assert sum(entry["all"]["n"] for entry in summary["by_band"].values()) == len(frame) - 1
    text = readme(summary, "python -m benchmarks.surrogate_physics")
    assert "| elite (n = " in text and "What it allows one to conclude" in text
