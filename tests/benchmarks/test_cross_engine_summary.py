"""The cross-engine study's summary (``benchmarks/cross_engine.py``): counted from its files."""

from __future__ import annotations

import pandas as pd

from benchmarks.cross_engine import band_evidence, walks_in_other
from qdmod.robots.cross_engine import MUJOCO_OVER_PYBULLET


def study_audit(path, rows: list[tuple[str, str, float, float]]) -> None:
    """A MuJoCo-study audit file: (source, verdict, MuJoCo median, PyBullet median) rows."""
    pd.DataFrame(rows, columns=["source", "verdict", "median_fitness", "pybullet_median"]) \
        .to_csv(path, index=False)


def test_the_band_is_checked_against_every_robot_that_walks_in_both(tmp_path) -> None:
    low, high = MUJOCO_OVER_PYBULLET
    study = tmp_path / "audit.csv"
    study_audit(study, [
        ("elite", "walks", 0.30, 0.30),  # ratio 1: inside
        ("elite", "walks", 0.30, 0.30 / (high * 1.5)),  # above the band
        ("elite", "chaotic", 0.30, 0.01),  # not walking in MuJoCo: not counted
        ("elite", "walks", 0.30, 0.01),  # stays put in PyBullet: not counted
        ("random", "walks", 0.30, 0.30),  # random robots are not elites: not counted
    ])
    text = band_evidence(pd.Series([low * 0.5, 1.0]), study)
    assert "4 robots" in text
    assert "**2 inside** (50%)" in text
    assert f"ratios {low * 0.5:.2f} to {high * 1.5:.2f}" in text


def test_without_robots_that_walk_in_both_the_band_is_not_checked(tmp_path) -> None:
    text = band_evidence(pd.Series(dtype=float), tmp_path / "absent.csv")
    assert "not checked" in text


def test_a_robot_that_passes_every_check_but_stays_put_does_not_walk() -> None:
    table = pd.DataFrame({
        "own_verdict": ["walks", "walks", "walks", "chaotic"],
        "median_fitness": [0.30, 0.30, 0.30, 0.30],
        "other_verdict": ["walks", "walks", "chaotic", "walks"],
        "other_median_fitness": [0.25, 0.01, 0.25, 0.25],  # the second hardly moves
    })
    assert walks_in_other(table) == "1 of 3"
