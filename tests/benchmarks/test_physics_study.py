"""The physics study's candidates and its table (``benchmarks/physics_study.py``)."""

from __future__ import annotations

import pandas as pd

from benchmarks.physics_study import CANDIDATES, candidate_row, study_markdown
from qdmod.robots.audit import CHECKS
from qdmod.robots.physics import DEFAULT_PHYSICS, LEGACY_PHYSICS


def test_candidates_name_their_settings_whatever_the_defaults() -> None:
    assert CANDIDATES["200 it"].friction_anchors is False
    assert CANDIDATES["200 it"].cone_friction is False
    assert CANDIDATES["100 it, cone, anchors"].cone_friction is True
    assert CANDIDATES["100 it, anchors, 1/480 s"].timestep == 1 / 480
    assert CANDIDATES["qdmod 0.1: 20 it, parent links excluded"] == LEGACY_PHYSICS
    assert DEFAULT_PHYSICS in CANDIDATES.values()


def audits(source: str, failed: dict[str, int], n: int) -> pd.DataFrame:
    """``n`` audited robots of ``source``, the first ``failed[check]`` failing ``check``."""
    rows = []
    for i in range(n):
        row = {"source": source, "fitness": 0.1 * i, "still_fitness": 0.001 * i,
               "lucky_start": i == 0, "numerics_sensitive": i < failed.get("numerics", 0)}
        for check in CHECKS:
            row[f"{check}_ok"] = i >= failed.get(check, 0)
        row["trusted"] = (all(row[f"{c}_ok"] for c in CHECKS) and not row["lucky_start"]
                          and not row["numerics_sensitive"])
        rows.append(row)
    return pd.DataFrame(rows)


def test_a_candidates_row_counts_its_checks_per_source() -> None:
    table = pd.concat([audits("random", {"still": 1}, 4),
                       audits("elite", {"numerics": 3, "interpenetration": 1}, 5)])
    row = candidate_row("200 it", CANDIDATES["200 it"], table, {"us_per_step": 130.0,
                                                               "eval_s": 0.7})
    assert row["random_still"] == "3/4" and row["random_numerics"] == "4/4"
    assert row["elite_numerics"] == "2/5" and row["elite_interpenetration"] == "4/5"
    assert row["elite_trusted"] == "2/5"
    assert row["elite_worst_still_mm"] == 4.0
    assert row["elite_lucky_starts"] == 1
    assert row["default"] == (CANDIDATES["200 it"] == DEFAULT_PHYSICS)
    text = study_markdown(pd.DataFrame([row]))
    assert "| 200 it | 130 | 3/4, 4/4, 4/4, 4/4 | 5/5, 4/5, 5/5, 2/5 | 2/5 | 4.0 mm | 1 |" in text


def test_the_default_is_marked_in_the_table() -> None:
    label = next(k for k, v in CANDIDATES.items() if v == DEFAULT_PHYSICS)
    row = candidate_row(label, DEFAULT_PHYSICS, audits("elite", {}, 2))
    assert f"| **{label}** (default) |  |" in study_markdown(pd.DataFrame([row]))
