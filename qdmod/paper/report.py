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
from qdmod.paper.plan import SURROGATE_TASK, TERRAINS_TRANSFER, RunSpec
from qdmod.paper.runner import is_complete, make_task, run_directory
from qdmod.paper.scales import PAPER_STRATEGIES, SCALES, Scale
from qdmod.robots.physics import Physics

ORDER = list(PAPER_STRATEGIES.values())  # SOFO, MOFD, QDSA
#: The ratios of the paper's own scale, by name (the report's header).
PAPER_RATIOS = SCALES["paper"].ratios()
#: The per-run columns of the summary table, with their labels.
SUMMARY_METRICS = {
    "best_fitness": "best fitness (m)",
    "coverage_reachable": "coverage of reachable cells",
    "qd_score": "QD-score",
    "ancestry_coverage_reachable": "ancestry coverage of reachable cells",
}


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
    ``ancestry_coverage``,
    ``ancestry_coverage_reachable``, ``ancestry_qd_score``.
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
        rows.append(row)
    return pd.DataFrame(rows)


def _figure(out: Path, name: str, fig: Any, formats: Sequence[str]) -> str:
    save_figure(fig, out, name, formats)
    return f"![{name}]({name}.png)" if "png" in formats else f"`{name}`"


#: Runs per strategy shown in the best-robots figure (the paper's three best).
BEST_RUNS = 3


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
            try:
                _, robots = run_robots(directory, top=1)
                robot = robots.iloc[0]
                population = pd.read_csv(directory / "population.csv")
                row = population[population["id"] == robot["id"]].iloc[0]
                descriptors = {name: float(row[name]) for name in names if name in row}
            except (ValueError, IndexError, OSError) as exc:
                panels.append(RobotPanel(strategy, label, np.nan, {}, note=str(exc)))
                continue
            try:
                image = robot_picture(from_json(robot["genome"]), spec.terrain,
                                      spec.task_params.get("warmup_seconds", 2.0),
                                      physics=physics)
                note = ""
            except (ValueError, RuntimeError) as exc:
                image, note = None, f"no picture: {exc}"
            panels.append(RobotPanel(strategy, label, float(robot["fitness"]), descriptors,
                                     image, note))
    return panels


def _performance(root: Path, specs: Sequence[RunSpec], table: pd.DataFrame, out: Path,
                 formats: Sequence[str]) -> tuple[list[str], list[check.Finding]]:
    perf = table[table["experiment"] == "performance"]
    lines = ["## 1. Performance and diversity (flat terrain)", ""]
    if perf.empty:
        return [*lines, "No performance run is complete.", ""], []
    present = [s for s in ORDER if (perf["strategy"] == s).any()]
    metrics = {k: v for k, v in SUMMARY_METRICS.items() if k in perf}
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
    panels = best_robot_panels(root, specs, perf)
    lines += [_figure(out, "best_robots", best_robots(panels, present), formats), "",
              f"*The best robot of each of the {BEST_RUNS} best runs per strategy (the "
              "paper's best-robots figure), replayed by qdmod under the suite's physics "
              "and pictured once settled, with its recorded fitness and descriptors.*", ""]
    found = [
        check.best_of("QDSA (MAP-Elites) evolves the highest-performing robots",
                      perf, "best_fitness", "QDSA", present),
        check.best_of("QDSA generates the largest morphological diversity "
                      "(coverage of reachable cells)", perf, "coverage_reachable", "QDSA",
                      present),
        check.all_differ("The QD-scores of all three strategies differ significantly",
                         perf, "qd_score", present),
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
                      perf, "age", "SOFO", present, lowest=True),
        *_ancestor_findings(perf, present),
        check.best_of("QDSA's ancestors cover the largest area of the descriptor space",
                      perf, "ancestry_coverage_reachable", "QDSA", present),
        check.best_of("QDSA's ancestors are both diverse and high-performing "
                      "(ancestry QD-score)", perf, "ancestry_qd_score", "QDSA", present),
        check.at_least("Ancestry coverage and QD-score predict maximum fitness (linear model "
                       f"`{PAPER_MODEL.formula}` over {PAPER_MODEL.points}, the reading of "
                       "the paper's wording; the other specifications' R² in section 3)",
                       r2, 0.8, "R²"),
    ]
    return lines, found


def _transfer(table: pd.DataFrame, out: Path, formats: Sequence[str]
              ) -> tuple[list[str], list[check.Finding]]:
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
        own = [g for g in ORDER if (part["group"] == g).any()]
        seeded = [g for g in ["SOFO†", "MOFD†", "QDSA"] if (part["group"] == g).any()]
        lines += [f"### {terrain}", "",
                  markdown_table(summary_table(part.assign(strategy=part["group"]),
                                               {"best_fitness": "best fitness (m)",
                                                "coverage_reachable": "coverage of "
                                                "reachable cells"},
                                               [g for g in groups if g in set(part["group"])])),
                  ""]
        found += [
            check.best_of(f"QDSA regains the best fitness after the transfer to {terrain}",
                          part, "best_fitness", "QDSA", own),
            check.none_differ(f"From QDSA's population, SOFO, MOFD and QDSA do not differ "
                              f"on {terrain}", part, "best_fitness", seeded),
        ]
    lines += [_figure(out, "transfer_fitness", transfer_fitness(transfer, terrains, groups),
                      formats), "", "*Final best fitness of every transfer run.*", ""]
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


def _sweep(table: pd.DataFrame, out: Path, formats: Sequence[str]
           ) -> tuple[list[str], list[check.Finding]]:
    sweep = table[table["experiment"] == "sweep"]
    lines = ["## 4. Parameter sweep", ""]
    if sweep.empty:
        return [*lines, "No sweep run is complete.", ""], []
    present = [s for s in ORDER if (sweep["strategy"] == s).any()]
    means = (sweep.groupby(["strategy", "p_morph", "sigma"], sort=False)["best_fitness"]
             .agg(["mean", "count"]).reset_index()
             .rename(columns={"mean": "mean best fitness (m)", "count": "runs"}))
    models = sweep_models(sweep)
    best = {strategy: (p_morph, sigma) for strategy, p_morph, sigma
            in zip(models["strategy"], models["best_p_morph"], models["best_sigma"],
                   strict=True)}
    lines += [markdown_table(means), "",
              "Linear model per strategy over the grid (R² is left out when the model "
              "has as many coefficients as runs); the circled cell is its best "
              "combination:", "",
              markdown_table(models), "",
              _figure(out, "sweep_grid", sweep_grid(sweep, present, best), formats), "",
              "*Mean final best fitness over the sweep's grid.*", ""]
    found = [check.best_of("QDSA is on average better than SOFO and MOFD, whatever the "
                           "parameters (all sweep runs pooled)", sweep, "best_fitness",
                           "QDSA", present)]
    return lines, found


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
            "; ".join(f"`{a.name}` in {PAPER_STRATEGIES[a.strategy]}: {a.defect}"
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
                     _transfer(table, root, formats),
                     _genealogy(root, specs, table),
                     _sweep(table, root, formats)):
            sections += part[0]
            found += part[1]
    frame = pd.DataFrame([vars(f) for f in found], columns=["claim", "verdict", "evidence"])
    frame.to_csv(root / "findings.csv", index=False)
    lines += ["## The paper's findings at this scale", "",
              f"{(frame['verdict'] == check.REPRODUCED).sum()} of {len(frame)} reproduced. "
              "A claim that a strategy is best is *reproduced* when its mean is highest and "
              "every Holm-corrected Mann-Whitney U test against it has p < 0.05, *not "
              "significant* when its mean is highest but a test is not, *too few runs* when no "
              "test could reach p < 0.05 with this many repetitions (e.g. 2 runs against 2: "
              "the smallest possible p is 1/3). A claim of no difference is *reproduced* "
              "when no test is significant and the tests could have been.", ""]
    lines += [f"- **{f.verdict}**: {f.claim}. {f.evidence}" for f in found] + [""]
    # The header and findings alone (no figures), for pages that include the results.
    (root / "summary.md").write_text("\n".join(lines[1:]))
    lines += sections
    path = root / "report.md"
    path.write_text("\n".join(lines))
    return path
