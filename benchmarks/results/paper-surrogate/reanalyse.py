"""Re-runs the analysis of the committed surrogate study from its committed files (issue 27).

    python reanalyse.py

Writes ``reanalysis.md`` here and in ``../paper-surrogate-medium-partial/``: the fitness
model in every specification (``qdmod.analysis.FITNESS_MODELS``) with each R² and the
verdict under the paper's reading, and the ancestor finding with the count it uses.
Only what the committed files hold is recomputed: ``performance/ancestry.csv`` (every run
at ten evaluation counts) and ``runs.csv`` (each run's final population). The ancestors
counted with multiplicity need each run's ``lineage.sqlite``, which is not committed.
"""
from pathlib import Path

import numpy as np
import pandas as pd

from qdmod.analysis import FITNESS_MODELS, fit_fitness_model, fit_fitness_models
from qdmod.analysis.report import MODEL_READING, markdown_table, models_table
from qdmod.paper import findings as check
from qdmod.paper.report import ORDER

HERE = Path(__file__).resolve().parent
MEDIUM = HERE.parent / "paper-surrogate-medium-partial"
FINAL_ONLY = [spec for spec in FITNESS_MODELS if spec.final_only]


def not_regenerated(lineage: str, runs_again: str) -> str:
    """What the committed files do not suffice for, and what regenerating it takes."""
    return ("Not regenerated: the ancestors counted with multiplicity "
            "(`log10_ancestors_multiplicity`) and their finding, the figures and the reports. "
            f"They need each run's `lineage.sqlite` (in `runs/`{lineage}, gitignored, not "
            "committed); `report.md`, `findings.csv`, `summary.md` and `performance/` were "
            "written by the version of qdmod that made the runs. Regenerating them means "
            f"running the runs again ({runs_again}), then `qdmod bench paper ... "
            "--report-only` as README.md says.")


def final_points(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs.csv``'s performance runs as the model's table (one final point per run)."""
    perf = runs[runs["experiment"] == "performance"]
    return perf.rename(columns={"key": "run", "best_fitness": "max_fitness"})


def model_section(title: str, table: pd.DataFrame, specs=None) -> list[str]:
    """The fitness model's variants on ``table`` and the verdict under the paper's reading."""
    models = fit_fitness_models(table) if specs is None else fit_fitness_models(table, specs=specs)
    lines = [f"### {title}", "", markdown_table(models_table(models)), ""]
    if specs is None:
        r2 = fit_fitness_model(table).rsquared
        found = check.at_least("Ancestry coverage and QD-score predict maximum fitness",
                               r2, 0.8, "R²")
        lines += [f"Verdict under the paper's reading: **{found.verdict}**: {found.evidence}.",
                  ""]
    return lines


def ancestor_lines(runs: pd.DataFrame) -> list[str]:
    """The ancestor finding, counted distinct (the only count ``runs.csv`` holds)."""
    perf = runs[runs["experiment"] == "performance"]
    present = [s for s in ORDER if (perf["strategy"] == s).any()]
    found = check.best_of("SOFO's robots have by far the most ancestors (counted distinct: "
                          "`num_ancestors`)", perf, "num_ancestors", "SOFO", present)
    return [f"- **{found.verdict}**: {found.claim}. {found.evidence}", ""]


def surrogate_page() -> list[str]:
    """``reanalysis.md`` of the paper-budget study (both suites)."""
    lines = ["# The surrogate study re-analysed from its committed files", "",
             "Written by `reanalyse.py` from `*/performance/ancestry.csv` and `*/runs.csv`."
             " Every specification of the fitness model is fitted on the same "
             "observations (run × evaluation count with positive ancestry coverage and "
             "QD-score; final-points rows: each run's last count, 100 000 evaluations).",
             "", MODEL_READING, "", "## The fitness model", ""]
    for suite in ("fixed", "stale-diversity"):
        table = pd.read_csv(HERE / suite / "performance" / "ancestry.csv")
        lines += model_section(f"`{suite}/`", table)
        # runs.csv's final populations are ancestry.csv's last rows: the same fit
        runs = final_points(pd.read_csv(HERE / suite / "runs.csv"))
        again = fit_fitness_models(runs, specs=FINAL_ONLY)["rsquared"].to_numpy()
        models = fit_fitness_models(table)
        np.testing.assert_allclose(again, models.loc[models["points"].str.startswith("each"),
                                                     "rsquared"], rtol=1e-6)
    lines += ["## The number of ancestors", "",
              "Counted distinct, from `runs.csv` (final-population means; the same numbers "
              "as the committed findings):", ""]
    for suite in ("fixed", "stale-diversity"):
        lines += [f"`{suite}/`:", "", *ancestor_lines(pd.read_csv(HERE / suite / "runs.csv"))]
    return [*lines, not_regenerated(", about 350 MB a run",
                                    "README.md: about 2 h 10 min of both cores for the "
                                    "two suites"), ""]


def medium_page() -> list[str]:
    """``reanalysis.md`` of the medium-scale partial study (final points only)."""
    runs = pd.read_csv(MEDIUM / "runs.csv")
    return ["# The medium-scale partial study re-analysed from its committed files", "",
            "Written by `../paper-surrogate/reanalyse.py` from `runs.csv`, the only table "
            "committed here: each run's final population (30 000 evaluations), so only the "
            "final-points specifications can be fitted. The specifications over every run "
            "× evaluation count, the paper's reading among them, need the runs' ancestry "
            "over time (`performance/ancestry.csv`, not committed here), and "
            "`log(evaluations)` is the same for every final point.", "",
            *model_section("Final points", final_points(runs), specs=FINAL_ONLY),
            "Verdict under the paper's reading: **not measured** (it needs the time "
            "series).", "", "## The number of ancestors", "", *ancestor_lines(runs),
            not_regenerated("", "README.md: about 75 s a run"), ""]


if __name__ == "__main__":
    (HERE / "reanalysis.md").write_text("\n".join(surrogate_page()))
    (MEDIUM / "reanalysis.md").write_text("\n".join(medium_page()))
