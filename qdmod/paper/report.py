"""The benchmark suite's report: ``OUT/report.md`` with its figures and tables.

Sections: the runs and their cost; performance and diversity (a summary table per
strategy with 95% confidence intervals and Mann-Whitney U + Holm p-values, and the full
:func:`qdmod.analysis.analyse` report of the performance runs, genealogy included, under
``OUT/performance/``); terrain transfer; the parameter sweep with its linear model; and
one line per finding of the paper saying whether it reproduced at this scale.
"""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from qdmod.optional import optional_import

with optional_import("statsmodels", extra="analysis", purpose="the paper's report (qdmod.paper)"):
    import statsmodels.formula.api as smf

from qdmod.analysis.ancestry import population_ancestry
from qdmod.analysis.corrected import TABLE_FILE as REEVALUATION_FILE
from qdmod.analysis.corrected import corrected_table
from qdmod.analysis.figures import save_figure
from qdmod.analysis.report import (
    ANCESTRY_FILE,
    MODEL_READING,
    analyse,
    markdown_table,
    models_table,
    summary_table,
    tests_table,
)
from qdmod.analysis.runs import ancestry_table, load_runs
from qdmod.analysis.statistics import PAPER_MODEL, fit_fitness_model, fit_fitness_models
from qdmod.lineage.store import LineageStore
from qdmod.paper import findings as check
from qdmod.paper.ablations import get_ablations
from qdmod.paper.figures import RobotPanel, best_robots, sweep_grid, transfer_fitness
from qdmod.paper.plan import TERRAINS_TRANSFER, RunSpec
from qdmod.paper.runner import AUDIT_FILE, is_complete, make_task, run_directory
from qdmod.paper.scales import PAPER_STRATEGIES, SCALES, Scale
from qdmod.paper.task_params import SURROGATE_TASK
from qdmod.paper.transfer_check import ABSOLUTE_CHANGE, RELATIVE_CHANGE, terrain_contact
from qdmod.robots.physics import Physics
from qdmod.task import REPLAYABLE

ORDER = list(PAPER_STRATEGIES.values())  # SOFO, MOFD, QDSA
#: The transfer runs that continue QDSA's population (the paper's dagger runs) and QDSA's
#: own: the groups of the paper's claim that they do not differ.
SEEDED_FROM_QDSA = ["SOFO†", "MOFD†", "QDSA"]
#: The ratios of the paper's own scale, by name (the report's header).
PAPER_RATIOS = SCALES["paper"].ratios()
#: The per-run columns of the summary table, with their labels (under physics; see
#: :func:`summary_metrics` for the surrogate's).
SUMMARY_METRICS = {
    "best_fitness": "best fitness (m)",
    "coverage_reachable": "coverage of reachable cells",
    "qd_score": "QD-score",
    "ancestry_coverage_reachable": "ancestry coverage of reachable cells",
}


def is_surrogate(specs: Sequence[RunSpec]) -> bool:
    """Whether the suite's runs are on the surrogate task (a formula, no unit)."""
    return any(spec.task == SURROGATE_TASK for spec in specs)


def fitness_label(specs: Sequence[RunSpec], what: str = "best fitness") -> str:
    """``what`` (a name of the fitness) as the suite's tables and axes label it.

    Under physics the fitness is a distance: ``"best fitness (m)"``. On the surrogate
    it is a formula without a unit: ``"best surrogate fitness"``.
    """
    if not is_surrogate(specs):
        return f"{what} (m)"
    head, _, tail = what.rpartition("fitness")
    return f"{head}surrogate fitness{tail}"


def summary_metrics(specs: Sequence[RunSpec]) -> dict[str, str]:
    """:data:`SUMMARY_METRICS` with the fitness labelled for the suite's task."""
    return {**SUMMARY_METRICS, "best_fitness": fitness_label(specs)}


def _ancestry_means(directory: Path, spec: RunSpec) -> dict[str, float]:
    """Final-population means of the stepping-stone metrics of one run."""
    path = directory / "lineage.sqlite"
    if not path.is_file():
        return {}
    store = LineageStore(path, readonly=True)
    try:
        per_member = population_ancestry(store, make_task(spec).descriptor_space)
    finally:
        store.close()
    means = per_member.drop(columns=["id", "fitness"]).mean(numeric_only=True)
    return {str(name): float(value) for name, value in means.items()}


def run_table(root: str | Path, specs: Sequence[RunSpec]) -> pd.DataFrame:
    """One row per complete run: its spec and final metrics (ancestry for performance).

    Columns: ``key``, ``experiment``, ``strategy`` (the paper's label), ``group``
    (the label, with ``†`` for a run seeded from QDSA's population), ``terrain``,
    ``repetition``, ``p_morph``, ``sigma``, ``evaluations``, ``best_fitness``,
    ``coverage_reachable``, ``qd_score``, ``run_seconds`` and, for performance runs,
    ``age``, ``num_ancestors`` (distinct), ``num_ancestors_multiplicity``,
    ``log10_ancestors_multiplicity`` (with multiplicity), ``ancestry_cells``,
    ``ancestry_coverage``, ``ancestry_coverage_reachable``, ``ancestry_qd_score``; for
    transfer runs ``first_robots`` (the source's robots in the first batch) and
    ``met_terrain`` (how many of them scored differently than on flat ground,
    :func:`~qdmod.paper.transfer_check.terrain_contact`).
    """
    rows = []
    for spec in specs:
        if not is_complete(root, spec):
            continue
        directory = run_directory(root, spec)
        last = pd.read_csv(directory / "metrics.csv").iloc[-1]
        seeded = spec.source_strategy not in (None, spec.strategy)
        row: dict[str, Any] = {
            "key": spec.key, "experiment": spec.experiment, "strategy": spec.label,
            "group": spec.label + ("†" if seeded else ""), "terrain": spec.terrain,
            "repetition": spec.repetition, "p_morph": spec.task_params.get("p_morph"),
            "sigma": spec.task_params.get("sigma"), "evaluations": int(last["evaluations"]),
            "best_fitness": float(last["best_fitness"]),
            "coverage_reachable": float(last["coverage_reachable"]),
            "qd_score": float(last["qd_score"]), "run_seconds": float(last["elapsed_s"]),
        }
        if spec.experiment == "performance":
            row.update(_ancestry_means(directory, spec))
        if spec.experiment == "transfer" and spec.source is not None:
            contact = terrain_contact(directory, run_directory(root, spec.source),
                                      make_task(spec))
            row.update(met_terrain=contact.changed, first_robots=contact.robots)
        rows.append(row)
    return pd.DataFrame(rows)


def audit_verdicts(root: Path, specs: Sequence[RunSpec]) -> pd.DataFrame:
    """Per strategy: how many of the checked best robots got each audit verdict.

    Read from the ``audit.csv`` the suite writes into each finished robot performance run
    (:func:`qdmod.paper.runner.check_best_robots`); runs without one are left out.

    Returns
    -------
    pandas.DataFrame
        Columns ``strategy``, ``runs``, ``robots``, one per verdict
        (:data:`qdmod.robots.audit.VERDICTS`) and ``trusted`` (the share that *walks*).
    """
    from qdmod.robots.audit import VERDICTS

    rows = []
    for label in ORDER:
        tables = [pd.read_csv(run_directory(root, s) / AUDIT_FILE) for s in specs
                  if s.experiment == "performance" and s.label == label
                  and is_complete(root, s) and (run_directory(root, s) / AUDIT_FILE).is_file()]
        if not tables:
            continue
        verdicts = pd.concat(tables)["verdict"]
        row: dict[str, Any] = {"strategy": label, "runs": len(tables), "robots": len(verdicts)}
        row.update({v: int((verdicts == v).sum()) for v in VERDICTS})
        row["trusted"] = f"{(verdicts == 'walks').mean():.0%}"
        rows.append(row)
    return pd.DataFrame(rows)


def _figure(out: Path, name: str, fig: Any, formats: Sequence[str]) -> str:
    save_figure(fig, out, name, formats)
    return f"![{name}]({name}.png)" if "png" in formats else f"`{name}`"


#: Runs per strategy shown in the best-robots figure (the paper's three best).
BEST_RUNS = 3
#: What the best-robots figure's captions add to the recorded fitness, where the run has it.
CHECKED_CAPTION = (", then (where the run was checked) its median over the re-evaluation's "
                   "fresh starts and its `qdmod audit` verdict (only *walks* is trusted), "
                   "and its")


def best_robot_panels(root: Path, specs: Sequence[RunSpec], table: pd.DataFrame,
                      runs: int = BEST_RUNS) -> list[RobotPanel]:
    """The best robot of each of the ``runs`` best performance runs per strategy.

    Each robot comes with a still from the project's own replay under the suite's physics.

    A robot that cannot be pictured (unstable once replayed, or no genome recorded) gets
    a panel saying why instead of stopping the report.
    """
    from qdmod.robots.audit import run_robots
    from qdmod.robots.encoding import from_json
    from qdmod.robots.replay import robot_picture

    physics = _suite_physics(root)
    by_key = {s.key: s for s in specs}
    perf = table[table["experiment"] == "performance"]
    panels = []
    for strategy in ORDER:
        best = (perf[perf["strategy"] == strategy]
                .sort_values("best_fitness", ascending=False, kind="stable").head(runs))
        for key in best["key"]:
            spec = by_key[key]
            directory = run_directory(root, spec)
            names = make_task(spec).descriptor_space.names
            label = f"r{spec.repetition}"
            surrogate = spec.task == SURROGATE_TASK
            try:
                _, robots = run_robots(directory, top=1, need=REPLAYABLE)
                robot = robots.iloc[0]
                population = pd.read_csv(directory / "population.csv")
                row = population[population["id"] == robot["id"]].iloc[0]
                descriptors = {name: float(row[name]) for name in names if name in row}
            except (ValueError, IndexError, OSError) as exc:
                panels.append(RobotPanel(strategy, label, np.nan, {}, note=str(exc),
                                         surrogate=surrogate))
                continue
            try:
                image = robot_picture(from_json(robot["genome"]), spec.terrain,
                                      spec.task_params.get("warmup_seconds", 2.0),
                                      physics=physics)
                note = ""
            except (ValueError, RuntimeError) as exc:
                image, note = None, f"no picture: {exc}"
            median, verdict = _checked(directory, int(robot["id"]))
            panels.append(RobotPanel(strategy, label, float(robot["fitness"]), descriptors,
                                     image, note, surrogate=surrogate, median=median,
                                     verdict=verdict))
    return panels


def _checked(directory: Path, ident: int) -> tuple[float, str]:
    """A robot's median over the re-evaluation's fresh starts and its audit verdict.

    NaN and "" where the run has no such file or the file no row for the robot.
    """
    median = _cell(directory / REEVALUATION_FILE, ident, "median")
    verdict = _cell(directory / AUDIT_FILE, ident, "verdict")
    return (np.nan if median is None else float(median),
            "" if verdict is None else str(verdict))


def _cell(path: Path, ident: int, column: str) -> Any:
    """``column`` of the row of individual ``ident`` in the CSV at ``path``, else None."""
    if not path.is_file():
        return None
    table = pd.read_csv(path)
    rows = table.loc[table["id"] == ident, column]
    return rows.iloc[0] if len(rows) and pd.notna(rows.iloc[0]) else None


def _performance(root: Path, specs: Sequence[RunSpec], table: pd.DataFrame, out: Path,
                 formats: Sequence[str]) -> tuple[list[str], list[check.Finding]]:
    perf = table[table["experiment"] == "performance"]
    lines = ["## 1. Performance and diversity (flat terrain)", ""]
    if perf.empty:
        return [*lines, "No performance run is complete.", ""], []
    present = [s for s in ORDER if (perf["strategy"] == s).any()]
    metrics = {k: v for k, v in summary_metrics(specs).items() if k in perf}
    lines += [
        "Final values per strategy: mean ± 95% confidence half-width (n runs).", "",
        markdown_table(summary_table(perf, metrics, present)), "",
        "Pairwise two-sided Mann-Whitney U tests, Holm-corrected per metric:", "",
        markdown_table(tests_table(perf, metrics, present)
                       [["metric", "a", "b", "U", "p", "p_holm", "significant"]]), "",
    ]
    dirs = [run_directory(root, s) for s in specs
            if s.experiment == "performance" and is_complete(root, s)]
    analyse(dirs, out / "performance", formats=formats)
    lines += ["Every figure of the performance runs and their genealogy (fitness and QD "
              "metrics over evaluations, niche heatmaps, ancestors and age, ancestry "
              "coverage and QD-score, the fitness model, ancestry trees) is in "
              "[performance/report.md](performance/report.md) (strategies there are "
              "named ga = SOFO, nsga2 = MOFD, map-elites = QDSA).", ""]
    for name in ("fitness", "final_fitness", "qd_metrics", "niches_runs", "ancestors_age",
                 "ancestry_qd", "fitness_prediction"):
        if (out / "performance" / f"{name}.png").is_file():
            lines += [f"![{name}](performance/{name}.png)", ""]
    corrected = corrected_table((s.key, s.label, run_directory(root, s)) for s in specs
                                if s.experiment == "performance" and is_complete(root, s))
    if len(corrected):
        lines += ["Recorded and corrected fitness of the runs re-evaluated with `qdmod "
                  "reevaluate` (each elite's median over fresh starts 1 mm apart; "
                  "*reproduced*: within 10 % or 2 cm of what it recorded):", "",
                  markdown_table(corrected), ""]
    verdicts = audit_verdicts(root, specs)
    if len(verdicts):
        lines += ["`qdmod audit` of the same best robots (*walks*: still when its servos "
                  "are held, no overlap or joint-limit excess, the same fitness from starts "
                  "1 mm apart and under finer numerics; only *walks* is trusted):", "",
                  markdown_table(verdicts), ""]
    panels = best_robot_panels(root, specs, perf)
    lines += [_figure(out, "best_robots", best_robots(panels, present), formats), "",
              f"*The best robot of each of the {BEST_RUNS} best runs per strategy (the "
              "paper's best-robots figure), replayed by qdmod under the suite's physics "
              "and pictured once settled, with its recorded "
              + ("surrogate fitness (the formula it was evolved on, no unit; not a "
                 "distance under the physics pictured)" if is_surrogate(specs)
                 else "fitness") + CHECKED_CAPTION + " descriptors.*", ""]
    found = [
        check.best_of("QDSA (MAP-Elites) evolves the highest-performing robots",
                      perf, "best_fitness", "QDSA", ORDER),
        check.best_of("QDSA generates the largest morphological diversity "
                      "(coverage of reachable cells)", perf, "coverage_reachable", "QDSA",
                      ORDER),
        check.all_differ("The QD-scores of all three strategies differ significantly",
                         perf, "qd_score", ORDER),
        check.at_least("Only QDSA consistently fills every reachable niche (its mean "
                       "coverage of reachable cells)",
                       float(perf.loc[perf["group"] == "QDSA", "coverage_reachable"].mean())
                       if (perf["group"] == "QDSA").any() else np.nan, 0.95,
                       "QDSA's mean coverage of reachable cells"),
    ]
    return lines, found


def _ancestry_over_time(root: Path, specs: Sequence[RunSpec]) -> pd.DataFrame:
    """The performance runs' stepping-stone metrics over evaluations.

    The table the performance analysis wrote (``performance/ancestry.csv``) when it
    covers exactly the complete runs, else computed anew.
    """
    dirs = [run_directory(root, s) for s in specs
            if s.experiment == "performance" and is_complete(root, s)]
    written = root / "performance" / ANCESTRY_FILE
    if written.is_file():
        table = pd.read_csv(written)
        if sorted(set(table["run"])) == sorted(d.name for d in dirs):
            return table
    groups = load_runs(dirs)
    try:
        return ancestry_table(groups)
    finally:
        for runs in groups.values():
            for run in runs:
                run.close()


#: The genealogy section's columns (final-population means per run), with their labels:
#: ancestors counted both ways (:mod:`qdmod.analysis.ancestry`).
GENEALOGY_METRICS = {"age": "age (evaluations)", "num_ancestors": "distinct ancestors",
                     "log10_ancestors_multiplicity": "log10 ancestors with multiplicity",
                     "ancestry_coverage_reachable": "ancestry coverage of reachable cells",
                     "ancestry_qd_score": "ancestry QD-score"}


def _fitness_model_lines(over_time: pd.DataFrame) -> tuple[list[str], float]:
    """The fitness model in every specification; the paper's reading's R² (the verdict's)."""
    try:
        model = fit_fitness_model(over_time, spec=PAPER_MODEL)
    except ValueError as exc:
        return [f"The fitness model could not be fitted: {exc}.", ""], np.nan
    models = fit_fitness_models(over_time)
    r2 = model.rsquared
    return [f"Linear model `{PAPER_MODEL.formula}` over {PAPER_MODEL.points} (coverage: "
            f"of reachable cells; both from ancestry): R² = {r2:.4f} (n = {model.n}; the "
            "paper reports 0.9084); coefficients in performance/report.md. Every "
            "specification, fitted "
            "on the same observations:", "",
            markdown_table(models_table(models)), "", MODEL_READING, ""], r2


def _ancestor_findings(perf: pd.DataFrame, present: Sequence[str]) -> list[check.Finding]:
    """The paper's claim on the number of ancestors, once per way of counting them."""
    found = [check.best_of("SOFO's robots have by far the most ancestors (counted distinct: "
                           "`num_ancestors`)", perf, "num_ancestors", "SOFO", present)]
    if "log10_ancestors_multiplicity" in perf:
        found.append(check.best_of(
            "SOFO's robots have by far the most ancestors (counted with multiplicity, the "
            "count the paper most likely means: `log10_ancestors_multiplicity`, log10 of "
            "the expanded ancestry tree's size)", perf, "log10_ancestors_multiplicity",
            "SOFO", present))
    return found


def _genealogy(root: Path, specs: Sequence[RunSpec], table: pd.DataFrame
               ) -> tuple[list[str], list[check.Finding]]:
    perf = table[table["experiment"] == "performance"]
    lines = ["## 3. Genealogy (stepping stones of the performance runs)", ""]
    if perf.empty or "ancestry_coverage_reachable" not in perf:
        return [*lines, "No performance run with a lineage is complete.", ""], []
    present = [s for s in ORDER if (perf["strategy"] == s).any()]
    columns = {k: v for k, v in GENEALOGY_METRICS.items() if k in perf}
    lines += ["Final-population means per run, then mean ± 95% CI over runs. Ancestors "
              "are counted two ways: *distinct* (an ancestor reached along several paths "
              "once) and *with multiplicity* (each path once: the nodes of the fully "
              "expanded ancestry tree, shown as the population mean of log10 of its size "
              "with the individual itself); see docs/stepping-stones.md.", "",
              markdown_table(summary_table(perf, columns, present)), ""]
    model_lines, r2 = _fitness_model_lines(_ancestry_over_time(root, specs))
    lines += model_lines
    found = [
        check.best_of("SOFO's generational replacement gives the youngest population",
                      perf, "age", "SOFO", ORDER, lowest=True),
        *_ancestor_findings(perf, ORDER),
        check.best_of("QDSA's ancestors cover the largest area of the descriptor space",
                      perf, "ancestry_coverage_reachable", "QDSA", ORDER),
        check.best_of("QDSA's ancestors are both diverse and high-performing "
                      "(ancestry QD-score)", perf, "ancestry_qd_score", "QDSA", ORDER),
        check.at_least("Ancestry coverage and QD-score predict maximum fitness (linear model "
                       f"`{PAPER_MODEL.formula}` over {PAPER_MODEL.points}, the reading of "
                       "the paper's wording; the other specifications' R² in section 3)",
                       r2, 0.8, "R²"),
    ]
    return lines, found


def _transfer(table: pd.DataFrame, specs: Sequence[RunSpec], out: Path,
              formats: Sequence[str]) -> tuple[list[str], list[check.Finding]]:
    transfer = table[table["experiment"] == "transfer"]
    lines = ["## 2. Terrain transfer", ""]
    if transfer.empty:
        return [*lines, "No transfer run is complete.", ""], []
    lines += ["Each performance run's final population continues on the new terrain for "
              "half the budget with the same strategy; `SOFO†` and `MOFD†` continue QDSA's "
              "population instead (the paper's dagger runs).", ""]
    groups = [g for g in [*ORDER, "SOFO†", "MOFD†"] if (transfer["group"] == g).any()]
    terrains = [t for t in TERRAINS_TRANSFER if (transfer["terrain"] == t).any()]
    found = []
    for terrain in terrains:
        part = transfer[transfer["terrain"] == terrain]
        met, robots = int(part["met_terrain"].sum()), int(part["first_robots"].sum())
        lines += [f"### {terrain}", "",
                  f"Robots that met the terrain: {met} of the {robots} flat-ground robots "
                  f"the {len(part)} runs started from ({met / max(robots, 1):.0%}) scored "
                  f"differently here in their first evaluation (by more than "
                  f"{RELATIVE_CHANGE:.0%} and {ABSOLUTE_CHANGE * 1000:g} mm).", ""]
        if met == 0:
            error = (f"the transfer to {terrain} measured nothing: every robot scored its "
                     "flat-ground fitness, so none reached the terrain's feature in the "
                     "simulated time (place the feature nearer, `Scale.feature_distance`, "
                     "or simulate longer)")
            lines += [f"**Error: {error}.**", ""]
            found += [check.Finding(f"QDSA regains the best fitness after the transfer to "
                                    f"{terrain}", check.NOT_MEASURED, error),
                      check.Finding(f"From QDSA's population, SOFO, MOFD and QDSA do not "
                                    f"differ on {terrain}", check.NOT_MEASURED, error)]
            continue
        summary = summary_table(part.assign(strategy=part["group"]),
                                {"best_fitness": fitness_label(specs),
                                 "coverage_reachable": "coverage of reachable cells"},
                                [g for g in groups if g in set(part["group"])])
        lines += [markdown_table(summary), ""]
        found += [
            check.best_of(f"QDSA regains the best fitness after the transfer to {terrain}",
                          part, "best_fitness", "QDSA", ORDER),
            check.none_differ(f"From QDSA's population, SOFO, MOFD and QDSA do not differ "
                              f"on {terrain}", part, "best_fitness", SEEDED_FROM_QDSA),
        ]
    figure = transfer_fitness(transfer, terrains, groups,
                              ylabel=fitness_label(specs, "final best fitness"))
    lines += [_figure(out, "transfer_fitness", figure, formats), "",
              "*Final best fitness of every transfer run.*", ""]
    return lines, found


def sweep_models(sweep: pd.DataFrame) -> pd.DataFrame:
    """Per strategy, the linear model ``best ~ log p_morph * log sigma`` and its choice.

    Returns one row per strategy: ``strategy``, ``n``, ``rsquared`` (NaN when the model
    is saturated, i.e. has as many coefficients as runs), and the grid point with the
    highest prediction, ``best_p_morph`` and ``best_sigma``, with ``predicted``.
    """
    rows = []
    for strategy, part in sweep.groupby("strategy", sort=False):
        data = part.assign(lp=np.log(part["p_morph"].astype(float)),
                           ls=np.log(part["sigma"].astype(float)))
        terms = [t for t, col in (("lp", "p_morph"), ("ls", "sigma"))
                 if data[col].nunique() > 1]
        formula = "best_fitness ~ " + (" * ".join(terms) if terms else "1")
        fit = smf.ols(formula, data=data).fit()
        grid = data[["p_morph", "sigma", "lp", "ls"]].drop_duplicates()
        predicted = np.asarray(fit.predict(grid), dtype=np.float64)
        best = int(np.argmax(predicted))
        saturated = fit.df_resid <= 0
        rows.append({"strategy": strategy, "n": len(part), "formula": formula,
                     "rsquared": np.nan if saturated else float(fit.rsquared),
                     "best_p_morph": float(grid["p_morph"].iloc[best]),
                     "best_sigma": float(grid["sigma"].iloc[best]),
                     "predicted": float(predicted[best])})
    return pd.DataFrame(rows)


def _sweep(table: pd.DataFrame, specs: Sequence[RunSpec], out: Path,
           formats: Sequence[str]) -> tuple[list[str], list[check.Finding]]:
    sweep = table[table["experiment"] == "sweep"]
    lines = ["## 4. Parameter sweep", ""]
    if sweep.empty:
        return [*lines, "No sweep run is complete.", ""], []
    present = [s for s in ORDER if (sweep["strategy"] == s).any()]
    means = (sweep.groupby(["strategy", "p_morph", "sigma"], sort=False)["best_fitness"]
             .agg(["mean", "count"]).reset_index()
             .rename(columns={"mean": fitness_label(specs, "mean best fitness"),
                              "count": "runs"}))
    models = sweep_models(sweep)
    best = {strategy: (p_morph, sigma) for strategy, p_morph, sigma
            in zip(models["strategy"], models["best_p_morph"], models["best_sigma"],
                   strict=True)}
    lines += [markdown_table(means), "",
              "Linear model per strategy over the grid (R² is left out when the model "
              "has as many coefficients as runs); the circled cell is its best "
              "combination:", "",
              markdown_table(models), "",
              _figure(out, "sweep_grid", sweep_grid(sweep, present, best, label=fitness_label(
                  specs, "mean final best fitness")), formats), "",
              "*Mean final best fitness over the sweep's grid.*", ""]
    found = [check.best_of("QDSA is on average better than SOFO and MOFD, whatever the "
                           "parameters (all sweep runs pooled)", sweep, "best_fitness",
                           "QDSA", ORDER)]
    return lines, found


#: How the report's verdicts are reached (:mod:`qdmod.paper.findings`), in words.
VERDICTS_TEXT = (
    "Every comparison is a two-sided Mann-Whitney U test, Holm-corrected among the pairs "
    "of a metric (alpha 0.05). A significant test decides whatever the number of runs: a "
    "claim that a strategy is best is *reproduced* when its mean is ahead of every other "
    "and every test against it is significant, and *not reproduced* when another "
    "strategy's mean is ahead and its test against it is significant. Otherwise a test "
    "that is not significant counts only if it could have detected the paper's effect: "
    "p < 0.05 within reach at these run counts and a power of at least "
    f"{check.MIN_POWER:g} for a large effect (Cohen's d = {check.EFFECT_SIZE:g}; the paper "
    "reports no means or spreads to take an effect size from). If not, the verdict is "
    "*inconclusive* (e.g. 2 runs against 2, where the smallest possible p is 1/3, or 10 "
    "against 10 among three strategies, power "
    f"{check.power(10, 10, 3):.2f}), never *not reproduced*. With that power a best-of "
    "claim is *not significant* when its mean is ahead but a test is not significant, and "
    "*not reproduced* when another mean is ahead. A claim that every pair differs is "
    "*reproduced* when every test is significant (else *inconclusive* or *not "
    "significant*); a claim of no difference is *not reproduced* when a test is "
    "significant and *reproduced* when none is and the tests had that power. A threshold "
    "(R², coverage) is *reproduced* or *not reproduced* as the value stands. A claim is "
    "*not measured* while a strategy it compares has no runs.")


def _suite_physics(root: Path) -> Physics:
    """The robot physics of the suite's runs (suite.json; none recorded: qdmod 0.1's)."""
    path = root / "suite.json"
    record = json.loads(path.read_text()) if path.is_file() else {}
    return Physics.from_config(record.get("physics"))


def _header(scale: Scale, commands: Sequence[str], table: pd.DataFrame, wall_seconds: float,
            specs: Sequence[RunSpec], root: Path) -> list[str]:
    done = sum(is_complete(root, s) for s in specs)
    versions = ", ".join(f"{pkg} {version(pkg)}" for pkg in
                         ("qdmod", "ribs", "pymoo", "deap", "pybullet", "numpy"))
    compute = float(table["run_seconds"].sum()) if len(table) else 0.0
    evaluations = int(table["evaluations"].sum()) if len(table) else 0
    surrogate = any(spec.task == SURROGATE_TASK for spec in specs)
    title = f"# qdmod benchmark suite: the paper's experiments at {scale.name} scale"
    if surrogate:
        title += " on the surrogate robot task (a formula, not physics)"
    ablated = get_ablations(name for spec in specs for name in spec.ablations)
    if ablated:
        title += (", with the original framework's defect"
                  f"{'s' if len(ablated) > 1 else ''} "
                  + " and ".join(f"`{a.name}`" for a in ablated) + " switched on")
    linked = [s for s in specs if run_directory(root, s).is_symlink()]
    physics = _suite_physics(root).describe()
    if surrogate:
        physics = ("none: the surrogate task's fitness is a formula "
                   "(qdmod.robots.SurrogateLocomotion); the best robots are pictured under "
                   + physics)
    return [
        title, "",
        *(f"- Command: `{command}`" for command in commands),
        f"- Runs complete: {done} of {len(specs)}; {evaluations} evaluations"
        + (f"; {len(linked)} of them linked from the suite without ablations, which they "
           "leave unchanged (`--runs-from`)" if linked else ""),
        f"- Wall time of the commands: {wall_seconds / 60:.1f} min; run time of the "
        f"complete runs, summed: {compute / 60:.1f} min",
        f"- Machine: {platform.platform()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}",
        f"- Versions: {versions}",
        f"- Robot physics: {physics}",
        "- Ablations (the original framework's defects switched back on): " + (
            "; ".join(f"`{a.name}` in {a.changes}: {a.defect}"
                      for a in ablated)
            or "none: every defect of the original framework is fixed"),
        f"- Scale: `{json.dumps(scale.to_dict())}`",
        "- The paper's ratios at this scale (the paper's in brackets): " + "; ".join(
            f"{name} {value} ({PAPER_RATIOS[name]})" for name, value in scale.ratios().items()),
        "- Strategies: SOFO = generational GA with elitism (`ga`), MOFD = NSGA-II with "
        "morphological-diversity objectives (`nsga2`), QDSA = MAP-Elites with curiosity "
        "(`map-elites`), with the paper's parameters scaled as above.", "",
    ]


def write_report(root: str | Path, scale: Scale, specs: Sequence[RunSpec], *,
                 commands: Sequence[str] = (), wall_seconds: float = 0.0,
                 formats: Sequence[str] = ("png", "pdf")) -> Path:
    """Writes ``root/report.md``, its figures, ``runs.csv``, ``findings.csv`` and ``summary.md``.

    ``summary.md`` holds the report's header and findings, without figures.

    Parameters
    ----------
    root : str or Path
        The suite's output directory (its runs under ``root/runs``).
    scale : Scale
    specs : sequence of RunSpec
        The planned runs; incomplete ones are left out of the analysis.
    commands : sequence of str
        The command lines that ran the suite (one per invocation), recorded in the report.
    wall_seconds : float
        Their wall time, summed.
    formats : sequence of str
        Figure formats.

    Returns
    -------
    Path
        ``root/report.md``.
    """
    root = Path(root)
    table = run_table(root, specs)
    table.to_csv(root / "runs.csv", index=False)
    lines = _header(scale, commands, table, wall_seconds, specs, root)
    found: list[check.Finding] = []
    sections = []
    if len(table):
        for part in (_performance(root, specs, table, root, formats),
                     _transfer(table, specs, root, formats),
                     _genealogy(root, specs, table),
                     _sweep(table, specs, root, formats)):
            sections += part[0]
            found += part[1]
    frame = pd.DataFrame([vars(f) for f in found], columns=["claim", "verdict", "evidence"])
    frame.to_csv(root / "findings.csv", index=False)
    counts = frame["verdict"].value_counts()
    lines += ["## The paper's findings at this scale", "",
              f"{counts.get(check.REPRODUCED, 0)} of {len(frame)} reproduced, "
              f"{counts.get(check.INCONCLUSIVE, 0)} inconclusive. " + VERDICTS_TEXT, ""]
    lines += [f"- **{f.verdict}**: {f.claim}. {f.evidence}" for f in found] + [""]
    # The header and findings alone (no figures), for pages that include the results.
    (root / "summary.md").write_text("\n".join(lines[1:]))
    lines += sections
    path = root / "report.md"
    path.write_text("\n".join(lines))
    return path
