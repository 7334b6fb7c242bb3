"""``qdmod bench compare``: findings side by side, and which depend on which defect."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from qdmod.cli import main
from qdmod.paper.ablation_report import FIXED, compare, read_suite

CLAIMS = ("SOFO's robots have by far the most ancestors",
          "QDSA generates the largest morphological diversity")


def write_suite(root: Path, ablations: list[str], verdicts: list[str],
                scale: str = "paper") -> Path:
    """A finished suite's files, as qdmod bench paper writes them."""
    root.mkdir(parents=True)
    (root / "suite.json").write_text(json.dumps(
        {"scale": scale, "task": "surrogate-locomotion", "ablations": ablations}))
    pd.DataFrame({"claim": CLAIMS, "verdict": verdicts,
                  "evidence": [f"means for {v}" for v in verdicts]}).to_csv(
        root / "findings.csv", index=False)
    pd.DataFrame({"key": ["performance/ga-flat-r0", "performance/nsga2-flat-r0",
                          "sweep/ga-pm0.1-s0.01-r0"],
                  "experiment": ["performance", "performance", "sweep"],
                  "strategy": ["SOFO", "MOFD", "SOFO"]}).to_csv(root / "runs.csv", index=False)
    return root


def test_a_finding_depends_on_a_defect_when_its_verdict_changes(tmp_path: Path) -> None:
    fixed = write_suite(tmp_path / "fixed", [], ["not reproduced", "reproduced"])
    stale = write_suite(tmp_path / "stale", ["stale-diversity"], ["reproduced", "reproduced"])
    table = compare([read_suite(fixed), read_suite(stale)])
    assert list(table.columns) == ["claim", FIXED, "with stale-diversity", "depends on"]
    assert table["depends on"].tolist() == ["stale-diversity", "none"]

    page = tmp_path / "out" / "ablations.md"
    assert main(["bench", "compare", str(fixed), str(stale), "--out", str(page)]) == 0
    text = page.read_text()
    assert (f"| {CLAIMS[0]} | not reproduced | reproduced | stale-diversity |") in text
    assert "performance runs: MOFD 1, SOFO 1" in text  # the sweep run is not counted
    assert "- with stale-diversity: means for reproduced" in text


def test_compare_refuses_what_it_cannot_compare(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    a = write_suite(tmp_path / "a", ["stale-diversity"], ["reproduced", "reproduced"])
    b = write_suite(tmp_path / "b", ["stale-diversity"], ["reproduced", "reproduced"])
    with pytest.raises(ValueError, match="exactly one suite without ablations, got 0 of 2"):
        compare([read_suite(a), read_suite(b)])
    small = write_suite(tmp_path / "small", [], ["reproduced", "reproduced"], scale="small")
    with pytest.raises(ValueError, match="different scales or tasks"):
        compare([read_suite(small), read_suite(a)])
    (tmp_path / "empty").mkdir()
    assert main(["bench", "compare", str(tmp_path / "empty"), str(a),
                 "--out", str(tmp_path / "x.md")]) == 1
    assert "suite.json is missing" in capsys.readouterr().err
    assert not (tmp_path / "x.md").exists()


def test_an_inconclusive_verdict_is_no_dependence(tmp_path: Path) -> None:
    fixed = write_suite(tmp_path / "fixed", [], ["inconclusive", "reproduced"])
    stale = write_suite(tmp_path / "stale", ["stale-diversity"],
                        ["reproduced", "inconclusive"])
    table = compare([read_suite(fixed), read_suite(stale)])
    assert table["depends on"].tolist() == ["cannot tell: stale-diversity"] * 2
    page = tmp_path / "ablations.md"
    assert main(["bench", "compare", str(fixed), str(stale), "--out", str(page)]) == 0
    assert "1 of 2 findings reproduced, 1 inconclusive" in page.read_text()
