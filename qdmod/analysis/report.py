"""``qdmod analyse``: every figure as PNG and PDF and a Markdown report of run directories.

::

    from qdmod.analysis import analyse
    analyse(["runs/me-1", "runs/me-2", "runs/ga-1", "runs/ga-2"], "report")

Runs are grouped by the strategy each recorded. The report (``report.md``) holds the
final best fitness, coverage and QD-score per strategy (mean and 95% CI over runs),
the pairwise Mann-Whitney U tests with Holm-corrected p-values, the stepping-stone
metrics of the final populations (ancestors counted distinct and with multiplicity) and
the linear model predicting maximum fitness from them, in every specification
(:data:`~qdmod.analysis.statistics.FITNESS_MODELS`). Figures that need a lineage store
or a known descriptor space are skipped, with a note, for runs that lack them.
"""

from __future__ import annotations

import argparse
import functools
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.optional import optional_import

with optional_import("matplotlib", extra="analysis",
                     purpose="qdmod.analysis (figures and reports)"):
    from matplotlib.figure import Figure

from qdmod.analysis import figures
from qdmod.analysis.corrected import corrected_table
from qdmod.analysis.runs import (
    RunGroups,
    ancestry_table,
    default_evaluations,
    descriptor_space,
    final_table,
    load_runs,
)
from qdmod.analysis.statistics import (
    FitnessModel,
    fit_fitness_model,
    fit_fitness_models,
    mean_ci,
    pairwise_mannwhitney,
)
from qdmod.descriptor_space import DescriptorSpace
from qdmod.task import AUDITABLE
from qdmod.tasks import task_capabilities

#: The stepping-stone metrics of every run and evaluation count, written beside the report.
ANCESTRY_FILE = "ancestry.csv"
#: Final metrics summarised and tested between strategies: column -> label.
FINAL_METRICS = {"best_fitness": "best fitness", "coverage": "coverage",
                 "qd_score": "QD-score"}
#: Stepping-stone metrics summarised at the last evaluation count: column -> label.
#: Ancestors are counted both ways (:mod:`qdmod.analysis.ancestry`): distinct, and with
#: multiplicity (the expanded ancestry tree, as the population mean of its log10 size).
ANCESTRY_METRICS = {"num_ancestors": "distinct ancestors",
                    "log10_ancestors_multiplicity": "log10 ancestors with multiplicity",
                    "age": "age (evaluations)",
                    "ancestry_coverage_reachable": "ancestry coverage of reachable cells",
                    "ancestry_qd_score": "ancestry QD-score"}
#: Why :data:`~qdmod.analysis.statistics.PAPER_MODEL` is the specification of the
#: fitness model the paper's wording supports best (said in every report).
MODEL_READING = (
    "The paper's wording (\"The linear model predicts maximum obtained fitness based on "
    "logarithmic coverage and QD-score, both from ancestry\", its estimate drawn over "
    "generations beside the fitness curves) supports `max_fitness ~ log(coverage) + "
    "qd_score` over every run × evaluation count best: \"logarithmic\" qualifies "
    "coverage alone (both logged would read \"the logarithms of coverage and QD-score\"), "
    "and a prediction drawn over time is fitted on the time series, not on final points. "
    "The verdict on the paper's claim (`qdmod bench paper`: R² ≥ 0.8) uses it; the other "
    "rows are the readings the wording leaves open, and "
    "`log(evaluations)` alone, a baseline of how much the evaluation count explains "
    "without any ancestry metric (ancestry metrics and maximum fitness all grow with "
    "time)."
)


# -- formatting -------------------------------------------------------------------------

def _number(value: Any, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    return f"{float(value):.{digits}g}"


def markdown_table(frame: pd.DataFrame) -> str:
    """A pandas table as a GitHub-flavoured Markdown table (numbers to 4 digits)."""
    header = "| " + " | ".join(str(c) for c in frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    rows = ["| " + " | ".join(_number(v) if not isinstance(v, str) else v for v in row)
            + " |" for row in frame.itertuples(index=False)]
    return "\n".join([header, rule, *rows])


def _mean_ci_text(values: np.ndarray) -> str:
    ci = mean_ci(values)
    n = int(ci.n)
    if n == 0:
        return "–"
    if n == 1:
        return f"{_number(float(ci.mean))} (n=1)"
    return f"{_number(float(ci.mean))} ± {_number(float(ci.half_width))} (n={n})"


def summary_table(frame: pd.DataFrame, metrics: Mapping[str, str],
                  order: Sequence[str]) -> pd.DataFrame:
    """Per strategy, ``mean ± 95% CI half-width (n)`` over runs of each metric column."""
    rows = []
    for strategy in order:
        part = frame[frame["strategy"] == strategy]
        if not len(part):
            continue
        row = {"strategy": strategy}
        for column, label in metrics.items():
            row[label] = _mean_ci_text(part[column].to_numpy(np.float64))
        rows.append(row)
    return pd.DataFrame(rows, columns=["strategy", *metrics.values()])


def tests_table(frame: pd.DataFrame, metrics: Mapping[str, str],
                order: Sequence[str]) -> pd.DataFrame:
    """Pairwise Mann-Whitney U tests (Holm-corrected per metric) of each metric column."""
    parts = []
    for column, label in metrics.items():
        samples = {s: frame.loc[frame["strategy"] == s, column].to_numpy(np.float64)
                   for s in order}
        tests = pairwise_mannwhitney(samples)
        tests.insert(0, "metric", label)
        parts.append(tests)
    return pd.concat(parts, ignore_index=True)


#: The coefficients' labels, per term of :data:`~qdmod.analysis.statistics.MODEL_TERMS`.
_TERM_LABELS = {"log_ancestry_coverage": "log(ancestry coverage)",
                "ancestry_qd_score": "ancestry QD-score",
                "log_ancestry_qd_score": "log(ancestry QD-score)",
                "log_evaluations": "log(evaluations)"}


def models_table(models: pd.DataFrame) -> pd.DataFrame:
    """:func:`~qdmod.analysis.statistics.fit_fitness_models`'s table, for a report.

    One row per specification: its formula, the points fitted, ``n``, R², adjusted R²
    and which is the paper's reading (with why a specification could not be fitted).
    """
    return pd.DataFrame({
        "specification": [f"`{f}`" for f in models["specification"]],
        "points": models["points"],
        "n": models["n"].astype(int),
        "R²": models["rsquared"],
        "adjusted R²": models["rsquared_adj"],
        "reading": ["the paper's (verdict)" if paper else (note or "variant")
                    for paper, note in zip(models["paper_reading"], models["note"],
                                           strict=True)],
    })


def model_table(model: FitnessModel) -> pd.DataFrame:
    """The fitted coefficients with their standard errors and p-values."""
    return pd.DataFrame({
        "term": ["intercept", *(_TERM_LABELS[t] for t in model.spec.terms)],
        "coefficient": model.params.to_numpy(),
        "std. error": model.bse.to_numpy(),
        "p": model.pvalues.to_numpy(),
    })


# -- the analysis -----------------------------------------------------------------------

class _Report:
    """Collects figures, tables and notes, and writes them."""

    def __init__(self, out: Path, formats: Sequence[str]) -> None:
        self.out = out
        self.formats = tuple(formats)
        self.lines: list[str] = []
        self.notes: list[str] = []
        self.files: list[Path] = []

    def figure(self, name: str, caption: str, make: Callable[[], Figure]) -> None:
        """Draws and saves one figure; a failure becomes a note instead.

        Without formats the figure is still made (so what it cannot show is still a
        note) but neither saved nor shown in the report.
        """
        try:
            fig = make()
        except (KeyError, ValueError) as exc:
            self.notes.append(f"Figure `{name}` skipped: {_reason(exc)}")
            return
        if not self.formats:
            return
        self.files += figures.save_figure(fig, self.out, name, self.formats)
        image = f"{name}.png" if "png" in self.formats else f"{name}.{self.formats[0]}"
        self.lines += [f"![{name}]({image})", "", f"*{caption}*", ""]

    def section(self, title: str, *paragraphs: str) -> None:
        """A heading and paragraphs (tables are paragraphs)."""
        self.lines += [f"## {title}", ""]
        for paragraph in paragraphs:
            self.lines += [paragraph, ""]


def _reason(exc: Exception) -> str:
    """An exception's message (without the quotes ``str(KeyError)`` adds)."""
    return str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)


def _safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "strategy"


def _spaces_known(groups: RunGroups, space: DescriptorSpace | None,
                  report: _Report) -> bool:
    try:
        for runs in groups.values():
            for run in runs:
                descriptor_space(run, space)
    except (KeyError, ValueError, TypeError) as exc:
        report.notes.append(
            f"Grid figures and stepping-stone metrics skipped: {_reason(exc)}")
        return False
    tasks = {str(run.config.get("task")) for runs in groups.values() for run in runs}
    if len(tasks) > 1:
        report.notes.append(f"The runs record {len(tasks)} different task configurations; "
                            "grids use the first run's.")
    return True


def _runs_section(groups: RunGroups, report: _Report) -> None:
    rows = [{"strategy": s, "runs": len(runs),
             "evaluations": ", ".join(sorted({_number(int(r.metrics["evaluations"].iloc[-1]))
                                               for r in runs if len(r.metrics)})),
             "with lineage": sum(r.lineage is not None for r in runs),
             "task": ", ".join(sorted({str(r.task_name) for r in runs}))}
            for s, runs in groups.items()]
    report.section("Runs", markdown_table(pd.DataFrame(rows)),
                   "Runs are grouped by the strategy each recorded in its configuration.")


def _performance_section(groups: RunGroups, report: _Report, grids: bool,
                         space: DescriptorSpace | None) -> None:
    order = list(groups)
    final = final_table(groups)
    report.section(
        "Final performance and diversity",
        "Last recorded batch of every run; mean ± 95% confidence interval half-width "
        "(t-based) over runs.",
        markdown_table(summary_table(final, FINAL_METRICS, order)),
    )
    tests = tests_table(final, FINAL_METRICS, order)
    report.section(
        "Pairwise tests",
        "Two-sided Mann-Whitney U test between every pair of strategies, p-values "
        "Holm-corrected within each metric; significant at α = 0.05.",
        markdown_table(tests) if len(tests) else "One strategy only: nothing to compare.",
    )
    report.section("Figures")
    report.figure("fitness", "Best fitness in the population over evaluations: mean and "
                  "95% CI over runs (clipped to the fitness's range).",
                  lambda: figures.fitness_over_evaluations(
                      groups, figures.fitness_floor(groups, space)))
    fitness_tests = tests_table(final, {"best_fitness": "best fitness"}, order)
    report.figure("final_fitness", "Best fitness after the last evaluation, every run; "
                  "brackets mark significant differences (Mann-Whitney U, Holm).",
                  lambda: figures.final_fitness(groups, fitness_tests))
    report.figure("qd_metrics", "Coverage (fraction of the grid's cells) and QD-score "
                  "over evaluations: mean and 95% CI.",
                  lambda: figures.qd_metrics_over_evaluations(groups))
    if not grids:
        return
    if not any(r.archive is not None for runs in groups.values() for r in runs):
        report.notes.append("Niche heatmaps skipped: no run has an archive.csv.")
        return
    for statistic, name, caption in (
        ("max", "niches_max_fitness", "Maximum fitness of each niche over a strategy's runs."),
        ("mean", "niches_mean_fitness", "Mean fitness of each niche over the runs that "
         "filled it."),
        ("count", "niches_runs", "Number of runs that filled each niche."),
    ):
        report.figure(name, caption,
                      functools.partial(figures.niche_heatmaps, groups, statistic, space))


def _corrected_section(groups: RunGroups, report: _Report) -> None:
    """Recorded and corrected figures of the runs ``qdmod reevaluate`` has seen."""
    table = corrected_table((run.name, strategy, run.path)
                            for strategy, runs in groups.items() for run in runs)
    if not len(table):
        if any(AUDITABLE in task_capabilities(run.task_name)
               for runs in groups.values() for run in runs):
            report.notes.append("No corrected figures: no run was re-evaluated "
                                "(`qdmod reevaluate RUN`).")
        return
    report.section(
        "Recorded and corrected fitness",
        "Each elite simulated again from fresh starts 1 mm apart (`qdmod reevaluate`); "
        "its median is its corrected fitness. *its median*: the recorded best robot's; "
        "*reproduced*: elites whose median is within 10 % (or 2 cm) of what they "
        "recorded. A recorded fitness is one sample, and an archive keeps each cell's "
        "luckiest.",
        markdown_table(table))


def _lineage_groups(groups: RunGroups, report: _Report) -> RunGroups:
    with_lineage = {s: [r for r in runs if r.lineage is not None] for s, runs in groups.items()}
    for strategy, runs in with_lineage.items():
        missing = len(groups[strategy]) - len(runs)
        if not runs:
            report.notes.append(f"Strategy `{strategy}` has no lineage store: it is left "
                                "out of the stepping-stone figures and the fitness model.")
        elif missing:
            report.notes.append(f"{missing} run(s) of `{strategy}` have no lineage store "
                                "and are left out of the stepping-stone analysis.")
    return {s: runs for s, runs in with_lineage.items() if runs}


def _lineage_section(groups: RunGroups, report: _Report, evaluations: Sequence[int] | None,
                     space: DescriptorSpace | None) -> None:
    lineage = _lineage_groups(groups, report)
    if not lineage:
        return
    ks = list(evaluations) if evaluations else default_evaluations(lineage)
    table = ancestry_table(lineage, ks, space)
    table.to_csv(report.out / ANCESTRY_FILE, index=False)
    order = list(groups)
    last = table[table["evaluations"] == table.groupby("run")["evaluations"].transform("max")]
    paragraphs = [
        f"Population means of each run at evaluations {', '.join(map(str, ks))} (every "
        f"run and count in `{ANCESTRY_FILE}`); the table gives them at the last of "
        "these: mean ± 95% CI over runs.",
        markdown_table(summary_table(last, ANCESTRY_METRICS, order)),
    ]
    model = None
    try:
        model = fit_fitness_model(table)
    except ValueError as exc:
        report.notes.append(f"Fitness model not fitted: {exc}.")
    if model is not None:
        dropped = len(table) - model.n
        paragraphs += [
            "Linear model (ordinary least squares) of a run's maximum fitness at an "
            "evaluation count on the log of its population's mean ancestry coverage and "
            f"its mean ancestry QD-score: R² = {model.rsquared:.4f} over {model.n} "
            f"observations (run × evaluation count; {dropped} with zero ancestry "
            "coverage left out). The paper reports R² = 0.9084.",
            markdown_table(model_table(model)),
            "Every specification of the model, fitted on the same observations (those "
            "with positive ancestry coverage and QD-score):",
            markdown_table(models_table(fit_fitness_models(table))),
            MODEL_READING,
        ]
    report.section("Stepping stones (genealogy)", *paragraphs)
    report.figure("ancestors_age", "Number of ancestors, distinct and with multiplicity "
                  "(log10 of the expanded ancestry tree's size), and age (evaluations since "
                  "entering the population), population means: mean and 95% CI over runs.",
                  lambda: figures.ancestors_and_age(table, order))
    report.figure("ancestry_qd", "Ancestry coverage and ancestry QD-score (each "
                  "individual's ancestors projected into the grid), population means.",
                  lambda: figures.ancestry_qd_metrics(table, order))
    if model is not None:
        report.figure("fitness_prediction", "Maximum fitness observed (mean and 95% CI) "
                      "and predicted by the linear model.",
                      lambda: figures.fitness_prediction(
                          table, model, order, figures.fitness_floor(lineage, space)))
    for strategy, runs in lineage.items():
        best = max(runs, key=lambda r: float(r.metrics["best_fitness"].iloc[-1]))
        report.figure(f"ancestry_tree_{_safe_name(strategy)}",
                      f"{strategy}: ancestry of the best individual of run {best.name}'s "
                      "final population, and its projection into the repertoire.",
                      functools.partial(figures.ancestry_tree, best, space=space))


def analyse(
    run_dirs: Iterable[str | Path],
    out_dir: str | Path,
    evaluations: Sequence[int] | None = None,
    space: DescriptorSpace | None = None,
    formats: Sequence[str] = ("png", "pdf"),
) -> Path:
    """Writes every figure and a Markdown report of the runs in ``run_dirs``.

    Parameters
    ----------
    run_dirs : iterable of str or Path
        Run directories (as :meth:`qdmod.Result.save` writes them); grouped by the
        strategy each recorded.
    out_dir : str or Path
        Created if missing; receives ``report.md`` and one file per figure and format.
    evaluations : sequence of int, optional
        Evaluation counts of the stepping-stone metrics; default ten evenly spaced
        counts every run reached.
    space : DescriptorSpace, optional
        Overrides the descriptor space rebuilt from the runs' task configs (needed for
        tasks not registered with :func:`qdmod.tasks.register_task`).
    formats : sequence of str
        Figure file formats; empty: no figures, the report's tables and notes only.

    Returns
    -------
    Path
        The report, ``out_dir/report.md``.
    """
    groups = load_runs(run_dirs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = _Report(out, formats)
    tasks = {run.task_name for runs in groups.values() for run in runs}
    try:
        _runs_section(groups, report)
        grids = _spaces_known(groups, space, report)
        _performance_section(groups, report, grids, space)
        _corrected_section(groups, report)
        if grids:
            _lineage_section(groups, report, evaluations, space)
    finally:
        for runs in groups.values():
            for run in runs:
                run.close()
    title = "# qdmod analysis"
    if "surrogate-locomotion" in tasks:
        title += (" — surrogate robot task (a formula, not physics: "
                  "qdmod.robots.SurrogateLocomotion)")
    text = [title, "", *report.lines]
    if report.notes:
        text += ["## Notes", "", *(f"- {note}" for note in report.notes), ""]
    path = out / "report.md"
    path.write_text("\n".join(text))
    return path


# -- command line -----------------------------------------------------------------------

def _evaluation_list(text: str) -> list[int]:
    """An argparse type: comma-separated positive integers, e.g. ``1000,5000,10000``."""
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated positive integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated positive integers, got {text!r}")
    return sorted(set(values))


def _run_directory(text: str) -> Path:
    """An argparse type: a directory holding a run's ``metrics.csv``."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"no such directory: {text}")
    if not (path / "metrics.csv").is_file():
        raise argparse.ArgumentTypeError(f"{text} is not a qdmod run directory "
                                         "(no metrics.csv)")
    return path


def add_analyse_command(subparsers: Any) -> argparse.ArgumentParser:
    """Adds ``analyse RUN_DIR... --out REPORT_DIR [--evaluations K1,K2,...]``.

    Parameters
    ----------
    subparsers
        The object ``ArgumentParser.add_subparsers`` returned. Its parser class is
        used, so a parser whose errors are one line keeps them one line.

    Returns
    -------
    argparse.ArgumentParser
        The new sub-parser (``args.command == "analyse"``).
    """
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "analyse", help="figures and a Markdown report of run directories",
        description="Figures (PNG and PDF) and a Markdown report of run directories, "
                    "grouped by their recorded strategy.")
    parser.add_argument("run_dirs", nargs="+", type=_run_directory, metavar="RUN_DIR",
                        help="run directories written by 'qdmod run'")
    parser.add_argument("--out", type=Path, required=True, metavar="REPORT_DIR",
                        help="output directory of report.md and the figures")
    parser.add_argument("--evaluations", type=_evaluation_list, default=None,
                        metavar="K1,K2,...",
                        help="evaluation counts of the stepping-stone metrics "
                             "(default: ten evenly spaced)")
    parser.add_argument("--no-figures", action="store_true",
                        help="write report.md and ancestry.csv only, without drawing the "
                             "figures (which takes most of the time)")
    return parser


def run_analyse(args: argparse.Namespace) -> int:
    """Runs ``qdmod analyse`` with parsed arguments; prints the report's path.

    Load errors raise ``FileNotFoundError`` / ``ValueError`` for the caller's error
    handling. Returns the exit status (0).
    """
    formats = () if getattr(args, "no_figures", False) else ("png", "pdf")
    path = analyse(args.run_dirs, args.out, evaluations=args.evaluations, formats=formats)
    print(f"report: {path}")
    return 0


__all__ = [
    "ANCESTRY_METRICS",
    "FINAL_METRICS",
    "MODEL_READING",
    "add_analyse_command",
    "analyse",
    "markdown_table",
    "model_table",
    "models_table",
    "run_analyse",
    "summary_table",
    "tests_table",
]
