"""``qdmod bench compare``: which of the paper's findings depend on which ablated defect.

It reads finished suites (each written by ``qdmod bench paper``, one of them without
ablations) and sets their findings side by side: a finding *depends on* a defect when
its verdict with the defect switched on differs from its verdict with every defect
fixed, both verdicts saying something (:data:`UNDECIDED`). A change to or from an
inconclusive verdict is not a dependence: the comparison "cannot tell".
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from qdmod.paper.cli import SUITE_FILE
from qdmod.paper.findings import INCONCLUSIVE, NOT_MEASURED, REPRODUCED

#: The label of the suite with every defect fixed.
FIXED = "defects fixed"
#: The verdict of a finding a suite's findings.csv does not hold.
NOT_ASSESSED = "not assessed"
#: Verdicts that say nothing either way: a change to or from one is not a dependence.
UNDECIDED = (INCONCLUSIVE, NOT_MEASURED, NOT_ASSESSED)


@dataclass(frozen=True)
class Suite:
    """One finished suite: where it is, what it switched on, its findings and runs."""

    root: Path
    scale: str
    task: str
    ablations: tuple[str, ...]
    findings: pd.DataFrame
    runs: pd.DataFrame

    @property
    def label(self) -> str:
        """``defects fixed``, or ``with`` and the ablations' names."""
        return "with " + " + ".join(self.ablations) if self.ablations else FIXED


def read_suite(root: str | Path) -> Suite:
    """The suite at ``root``; ``ValueError`` naming the file that is missing or broken."""
    root = Path(root)
    paths = {name: root / name for name in (SUITE_FILE, "findings.csv", "runs.csv")}
    for path in paths.values():
        if not path.is_file():
            raise ValueError(f"{path} is missing: is {root} a suite written by "
                             "qdmod bench paper (with its report)?")
    try:
        record = json.loads(paths[SUITE_FILE].read_text())
        findings = pd.read_csv(paths["findings.csv"])
        runs = pd.read_csv(paths["runs.csv"])
    except (ValueError, pd.errors.ParserError) as exc:
        raise ValueError(f"{root}: cannot read the suite's files: {exc}") from None
    missing = {"claim", "verdict", "evidence"} - set(findings.columns)
    if missing:
        raise ValueError(f"{paths['findings.csv']} lacks the columns {sorted(missing)}")
    return Suite(root=root, scale=str(record.get("scale")),
                 task=str(record.get("task", "locomotion")),
                 ablations=tuple(record.get("ablations", ())), findings=findings, runs=runs)


def compare(suites: Sequence[Suite]) -> pd.DataFrame:
    """One row per finding: its verdict in each suite, and the defects it depends on.

    Raises
    ------
    ValueError
        No suite (or more than one) is without ablations, or the suites are of
        different scales or tasks.
    """
    fixed = [s for s in suites if not s.ablations]
    if len(fixed) != 1:
        raise ValueError(f"compare needs exactly one suite without ablations, got "
                         f"{len(fixed)} of {len(suites)}")
    kinds = {(s.scale, s.task) for s in suites}
    if len(kinds) > 1:
        raise ValueError("the suites are of different scales or tasks: " + ", ".join(
            f"{s.root} ({s.scale}, {s.task})" for s in suites))
    base = fixed[0]
    table = base.findings[["claim"]].copy()
    for suite in suites:
        verdicts = suite.findings.set_index("claim")["verdict"]
        table[suite.label] = table["claim"].map(verdicts).fillna(NOT_ASSESSED)
    others = [s for s in suites if s.ablations]
    table["depends on"] = [_dependence(row, base, others) for _, row in table.iterrows()]
    return table


def _dependence(row: pd.Series, base: Suite, others: Sequence[Suite]) -> str:
    """The defects a finding's verdict depends on, and those it cannot tell about.

    ``"none"`` when no verdict changes; a defect whose suite (or the fixed one) has an
    :data:`UNDECIDED` verdict where the other differs is listed after "cannot tell:".
    """
    changed = [s for s in others if row[s.label] != row[base.label]]
    told = [row[base.label] not in UNDECIDED and row[s.label] not in UNDECIDED
            for s in changed]
    decided = [s.label.removeprefix("with ") for s, t in zip(changed, told, strict=True) if t]
    untold = [s.label.removeprefix("with ") for s, t in zip(changed, told, strict=True)
              if not t]
    parts = [", ".join(decided)] if decided else []
    if untold:
        parts.append("cannot tell: " + ", ".join(untold))
    return "; ".join(parts) or "none"


def comparison_markdown(suites: Sequence[Suite]) -> str:
    """The comparison as a page: the verdicts table, then each finding's numbers."""
    table = compare(suites)
    labels = [s.label for s in suites]
    lines = ["# Which of the paper's findings depend on the original framework's defects", ""]
    for suite in suites:
        performance = suite.runs[suite.runs["experiment"] == "performance"]
        counts = performance.groupby("strategy").size().to_dict()
        runs = ", ".join(f"{name} {n}" for name, n in sorted(counts.items())) or "none"
        reproduced = int((suite.findings["verdict"] == REPRODUCED).sum())
        inconclusive = int((suite.findings["verdict"] == INCONCLUSIVE).sum())
        lines.append(f"- **{suite.label}**: `{suite.root.name}` ({suite.scale} scale, "
                     f"{suite.task}; performance runs: {runs}); {reproduced} of "
                     f"{len(suite.findings)} findings reproduced, {inconclusive} "
                     "inconclusive")
    lines += ["", "A finding depends on a defect when its verdict with the defect switched "
              "on differs from its verdict with every defect fixed. An inconclusive verdict "
              "(too few runs for a test that is not significant to count) says nothing "
              "either way: a change to or from it is listed as *cannot tell*.", "",
              "| finding | " + " | ".join(labels) + " | depends on |",
              "|---|" + "---|" * (len(labels) + 1)]
    lines += [f"| {row['claim']} | " + " | ".join(row[label] for label in labels)
              + f" | {row['depends on']} |" for _, row in table.iterrows()]
    lines += ["", "## The numbers behind each verdict", ""]
    for claim in table["claim"]:
        lines.append(f"**{claim}**")
        for suite in suites:
            rows = suite.findings[suite.findings["claim"] == claim]
            evidence = rows["evidence"].iloc[0] if len(rows) else "not assessed"
            lines.append(f"- {suite.label}: {evidence}")
        lines.append("")
    return "\n".join(lines)


def add_compare_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``qdmod bench compare``."""
    parser.add_argument("suites", nargs="+", type=Path, metavar="SUITE",
                        help="output directories of qdmod bench paper: one without "
                             "ablations, the others with")
    parser.add_argument("--out", type=Path, required=True, help="the page to write (.md)")


def run_compare(args: argparse.Namespace) -> int:
    """Writes the comparison page; the exit status."""
    page = comparison_markdown([read_suite(root) for root in args.suites])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(page + "\n")
    print(f"comparison: {args.out}")
    return 0
