"""``qdmod bench paper`` at smoke scale: every run, the report and every figure, sane
numbers, and resumability (finished runs skipped, unfinished ones continued)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from qdmod.cli import main
from qdmod.lineage.store import LineageStore
from qdmod.paper.findings import VERDICTS
from qdmod.paper.finished import finished_path
from qdmod.paper.plan import plan
from qdmod.paper.runner import COMPLETE, execute, final_genomes, make_task, run_directory
from qdmod.paper.scales import SCALES

SMOKE = SCALES["smoke"]


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One smoke-scale run of the whole suite (about a minute)."""
    out = tmp_path_factory.mktemp("bench") / "smoke"
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        status = main(["bench", "paper", "--scale", "smoke", "--out", str(out),
                       "--formats", "png"])
    assert status == 0, buffer.getvalue()
    return out, buffer.getvalue()


def test_every_planned_run_completes_with_its_budget(suite: tuple[Path, str]) -> None:
    out, log = suite
    specs = plan(SMOKE)
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs["key"]) == sorted(s.key for s in specs)
    assert len(re.findall(r": ran, ", log)) == len(specs)
    by_key = runs.set_index("key")
    for spec in specs:
        assert by_key.loc[spec.key, "evaluations"] >= spec.evaluations
        assert (run_directory(out, spec) / COMPLETE).is_file()


def test_the_numbers_are_sane(suite: tuple[Path, str]) -> None:
    out, _ = suite
    runs = pd.read_csv(out / "runs.csv")
    for column in ("best_fitness", "qd_score", "run_seconds"):
        assert np.isfinite(runs[column]).all(), column
    assert runs["coverage_reachable"].between(0, 1).all()
    assert (runs["qd_score"] >= 0).all()
    perf = runs[runs["experiment"] == "performance"]
    assert perf["ancestry_coverage_reachable"].between(0, 1).all()
    assert (perf["ancestry_coverage_reachable"] >= perf["ancestry_coverage"]).all()
    assert (perf["num_ancestors"] >= 0).all() and (perf["age"] >= 0).all()
    assert set(runs["group"]) == {"SOFO", "MOFD", "QDSA", "SOFO†", "MOFD†"}
    transfer = runs[runs["experiment"] == "transfer"]
    assert set(transfer["terrain"]) == {"wall", "ripple"}
    sweep = runs[runs["experiment"] == "sweep"]
    assert set(sweep["p_morph"]) == set(SMOKE.sweep_p_morph)
    for terrain, part in transfer.groupby("terrain"):  # the terrain changed some scores
        assert part["met_terrain"].sum() > 0, terrain
        assert (part["met_terrain"] <= part["first_robots"]).all()


def test_the_report_has_every_section_figure_and_finding(suite: tuple[Path, str]) -> None:
    out, _ = suite
    report = (out / "report.md").read_text()
    for heading in ("## 1. Performance and diversity", "## 2. Terrain transfer",
                    "## 3. Genealogy", "## 4. Parameter sweep",
                    "## The paper's findings at this scale"):
        assert heading in report
    assert "qdmod bench paper --scale smoke" in report
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert {"transfer_fitness.png", "sweep_grid.png", "performance/final_fitness.png",
            "performance/ancestry_qd.png", "best_robots.png"} <= set(images)
    for image in images:
        assert (out / image).stat().st_size > 1000, image
    performance = (out / "performance" / "report.md").read_text()
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", performance):
        assert (out / "performance" / image).stat().st_size > 1000, image
    found = pd.read_csv(out / "findings.csv")
    assert len(found) == 15  # the ancestor claim once per count: distinct, with multiplicity
    assert set(found["verdict"]) <= set(VERDICTS)
    assert all(f"**{v}**: {c}" in report for v, c in zip(found["verdict"], found["claim"],
                                                         strict=True))


def test_a_suite_without_one_strategys_runs_gives_no_verdict_comparing_it(
        suite: tuple[Path, str], tmp_path: Path) -> None:
    """A suite stopped before QDSA's performance runs: every claim that compares the three
    strategies is "not measured", though SOFO's and MOFD's runs alone are tested."""
    out = tmp_path / "partial"
    shutil.copytree(suite[0], out, symlinks=True)
    specs = plan(SMOKE)
    qdsa = {s.key for s in specs if s.experiment == "performance" and s.strategy == "map-elites"}
    removed = [s for s in specs if s.key in qdsa or s.source in qdsa]  # and runs from them
    for spec in removed:
        shutil.rmtree(run_directory(out, spec))
        finished_path(out, spec).unlink(missing_ok=True)
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["bench", "paper", "--scale", "smoke", "--out", str(out),
                     "--report-only", "--formats", "png"]) == 0
    report = (out / "report.md").read_text()
    assert f"Runs complete: {len(specs) - len(removed)} of {len(specs)};" in report
    found = pd.read_csv(out / "findings.csv").set_index("claim")
    for claim in ("The QD-scores of all three strategies differ significantly",
                  "SOFO's generational replacement gives the youngest population",
                  "SOFO's robots have by far the most ancestors (counted distinct: "
                  "`num_ancestors`)"):
        assert found.loc[claim, "verdict"] == "not measured", claim
        assert found.loc[claim, "evidence"].startswith(
            "runs of SOFO, MOFD only; QDSA, which the claim compares, has none; so far: "
            "means SOFO "), claim


def test_each_performance_runs_best_robots_are_reevaluated_audited_and_packed(
        suite: tuple[Path, str]) -> None:
    """The scale's ``check_top`` best robots of every robot performance run, not others."""
    from qdmod.paper.report import audit_verdicts
    from qdmod.robots.audit import VERDICTS as AUDIT_VERDICTS

    out, _ = suite
    for spec in plan(SMOKE):
        directory = run_directory(out, spec)
        with tarfile.open(finished_path(out, spec), "r:xz") as tar:
            packed = set(tar.getnames())
        if spec.experiment != "performance":
            assert not (directory / "audit.csv").exists(), spec.key
            continue
        audit = pd.read_csv(directory / "audit.csv")
        population = pd.read_csv(directory / "population.csv")
        best = population.nlargest(SMOKE.check_top, "fitness")
        assert sorted(audit["id"]) == sorted(best["id"]), spec.key
        assert set(audit["verdict"]) <= set(AUDIT_VERDICTS)
        summary = json.loads((directory / "reevaluation.json").read_text())
        assert summary["elites"] == SMOKE.check_top
        assert {"audit.csv", "reevaluation.csv", "reevaluation.json"} <= packed
    verdicts = audit_verdicts(out, plan(SMOKE))
    assert list(verdicts["strategy"]) == ["SOFO", "MOFD", "QDSA"]
    assert (verdicts["robots"] == SMOKE.repetitions * SMOKE.check_top).all()
    assert (verdicts[list(AUDIT_VERDICTS)].sum(axis=1) == verdicts["robots"]).all()
    assert "`qdmod audit` of the same best robots" in (out / "report.md").read_text()


def test_the_genealogy_reads_the_ancestry_table_the_analysis_wrote(
        suite: tuple[Path, str]) -> None:
    from qdmod.analysis.runs import ancestry_table, load_runs
    from qdmod.paper.report import _ancestry_over_time

    out, _ = suite
    specs = [s for s in plan(SMOKE) if s.experiment == "performance"]
    written = pd.read_csv(out / "performance" / "ancestry.csv")
    assert set(written["run"]) == {run_directory(out, s).name for s in specs}
    groups = load_runs(run_directory(out, s) for s in specs)
    try:
        fresh = ancestry_table(groups)
    finally:
        for runs in groups.values():
            for run in runs:
                run.close()
    pd.testing.assert_frame_equal(_ancestry_over_time(out, specs), fresh, check_dtype=False)
    # a table that does not cover exactly the complete runs is not trusted: computed anew
    pd.testing.assert_frame_equal(_ancestry_over_time(out, specs[:-1]),
                                  fresh[fresh["run"] != run_directory(out, specs[-1]).name]
                                  .reset_index(drop=True), check_dtype=False)


def test_the_best_robots_are_each_strategys_best_runs_pictured(
        suite: tuple[Path, str]) -> None:
    from qdmod.paper.report import best_robot_panels

    out, _ = suite
    runs = pd.read_csv(out / "runs.csv")
    perf = runs[runs["experiment"] == "performance"]
    panels = best_robot_panels(out, plan(SMOKE), perf, runs=1)
    assert [q.strategy for q in panels] == ["SOFO", "MOFD", "QDSA"]
    for panel in panels:
        own = perf[perf["strategy"] == panel.strategy]
        best = own.loc[own["best_fitness"].idxmax()]
        # The best run's best robot: the best fitness of its final population.
        assert panel.run == f"r{best['repetition']}"
        population = pd.read_csv(out / "runs" / best["key"] / "population.csv")
        assert panel.fitness == population["fitness"].max()
        assert set(panel.descriptors) == {"rect_modules", "servo_modules"}
        # with what the run's check found of it: its median and its audit verdict
        robot = population.loc[population["fitness"].idxmax(), "id"]
        checked = pd.read_csv(out / "runs" / best["key"] / "reevaluation.csv")
        assert panel.median == checked.loc[checked["id"] == robot, "median"].item()
        audited = pd.read_csv(out / "runs" / best["key"] / "audit.csv")
        assert panel.verdict == audited.loc[audited["id"] == robot, "verdict"].item()
        assert panel.caption.endswith(f", median {panel.median:.3f}, {panel.verdict}")
        assert panel.image is not None and panel.image.shape == (360, 480, 3)
        assert panel.image.std() > 5          # a scene, not a blank frame
    assert len(best_robot_panels(out, plan(SMOKE), perf)) == 3 * SMOKE.repetitions


def test_rerunning_skips_every_finished_run(suite: tuple[Path, str],
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out, _ = suite
    metrics = {s.key: (run_directory(out, s) / "metrics.csv").read_text()
               for s in plan(SMOKE)}
    assert main(["bench", "paper", "--scale", "smoke", "--out", str(out),
                 "--experiments", "performance", "--formats", "png"]) == 0
    log = capsys.readouterr().out
    assert log.count(": skipped, ") == SMOKE.repetitions * 3
    assert ": ran, " not in log
    for key, text in metrics.items():
        assert (out / "runs" / key / "metrics.csv").read_text() == text


def test_an_unfinished_run_continues_to_the_uninterrupted_result(tmp_path: Path) -> None:
    """A run stopped at a checkpoint and run again ends as if it had never stopped."""
    spec = next(s for s in plan(SMOKE, ("performance",)) if s.strategy == "map-elites")
    execute(spec, tmp_path / "whole")
    short = dataclasses.replace(spec, evaluations=SMOKE.init_size["map-elites"]
                                + 4 * SMOKE.batch_size)
    execute(short, tmp_path / "cut")
    cut = run_directory(tmp_path / "cut", spec)
    (cut / COMPLETE).unlink()  # as if the process had died after that checkpoint,
    finished_path(tmp_path / "cut", spec).unlink()  # before it was finished and packed
    done = execute(spec, tmp_path / "cut")
    assert done["status"] == "resumed"
    whole = run_directory(tmp_path / "whole", spec)
    for name in ("metrics.csv", "archive.csv", "population.csv"):
        a = pd.read_csv(whole / name).drop(columns=["elapsed_s"], errors="ignore")
        b = pd.read_csv(cut / name).drop(columns=["elapsed_s"], errors="ignore")
        pd.testing.assert_frame_equal(a, b)
    assert json.loads((cut / COMPLETE).read_text())["evaluations"] == done["evaluations"]


def test_a_transfer_run_starts_from_its_source_population(suite: tuple[Path, str]) -> None:
    """SOFO† on the wall starts from QDSA's final elites, best first, cycled to mu."""
    out, _ = suite
    spec = next(s for s in plan(SMOKE) if s.key == "transfer/ga-from-map-elites-wall-r0")
    task = make_task(spec)
    seeds = final_genomes(run_directory(out, spec.source), task)
    expected = [task.representation.serialize(seeds[i % len(seeds)])
                for i in range(SMOKE.init_size["ga"])]
    store = LineageStore(run_directory(out, spec) / "lineage.sqlite", readonly=True)
    try:
        first = store.individuals().query("batch == 0").sort_values("id")
        texts = [store.individual(int(i), genomes=True)["genome"] for i in first["id"]]
    finally:
        store.close()
    assert (first["parent_0"] == -1).all() and (first["parent_1"] == -1).all()
    assert texts == expected


def test_bad_arguments_are_one_line_errors(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "paper", "--scale", "huge", "--out", str(tmp_path)])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit):
        main(["bench", "paper", "--experiments", "performance,nonsense", "--out",
              str(tmp_path)])
    assert "unknown experiment(s) 'nonsense'" in capsys.readouterr().err
    (tmp_path / "suite.json").write_text(json.dumps({"scale": "small"}))
    assert main(["bench", "paper", "--scale", "smoke", "--out", str(tmp_path),
                 "--report-only"]) == 1
    assert "scale 'small'" in capsys.readouterr().err
    shutil.rmtree(tmp_path)


def test_the_surrogate_suite_runs_without_transfer_and_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "surrogate"
    assert main(["bench", "paper", "--scale", "smoke", "--task", "surrogate", "--out",
                 str(out), "--formats", "png"]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["experiment"]) == {"performance", "sweep"}
    assert len(runs) == len(plan(SMOKE, ("performance", "genealogy", "sweep"),
                                 "surrogate-locomotion"))
    config = json.loads((out / "runs" / runs["key"].iloc[0] / "config.json").read_text())
    assert config["task"]["name"] == "surrogate-locomotion"
    report = (out / "report.md").read_text()
    assert report.startswith("# qdmod benchmark suite: the paper's experiments at smoke "
                             "scale on the surrogate robot task (a formula, not physics)")
    assert "## 3. Genealogy" in report and "best_robots.png" in report
    # the surrogate's fitness has no unit, and its robots' captions say what it is
    assert "| best surrogate fitness |" in report and "fitness (m)" not in report
    assert "recorded surrogate fitness (the formula it was evolved on, no unit" in report
    # 2 runs against 2 cannot be significant: inconclusive, never "not reproduced"
    found = pd.read_csv(out / "findings.csv")
    tested = found[found["evidence"].str.contains("Holm:")]
    assert len(tested) and (tested["verdict"] == "inconclusive").all(), tested
    assert tested["evidence"].str.contains("no test can reach p < 0.05 with").all()
    from qdmod.paper.report import best_robot_panels
    specs = plan(SMOKE, ("performance", "genealogy", "sweep"), "surrogate-locomotion")
    panels = best_robot_panels(out, specs, runs[runs["experiment"] == "performance"], runs=1)
    assert [q.strategy for q in panels] == ["SOFO", "MOFD", "QDSA"]
    for panel in panels:  # pictured under physics, captioned with the surrogate's number
        assert panel.surrogate and panel.image is not None, panel.note
        assert panel.caption == f"{panel.run}: surrogate fitness {panel.fitness:.3f}"
    # One task per output directory, and no transfer on a task that ignores the terrain.
    assert main(["bench", "paper", "--scale", "smoke", "--out", str(out)]) == 1
    assert "task 'surrogate-locomotion'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no transfer"):
        plan(SMOKE, ("transfer",), "surrogate-locomotion")


def test_an_ablated_suite_switches_the_defect_on_says_so_and_keeps_to_itself(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base, out = tmp_path / "fixed", tmp_path / "stale"
    common = ["bench", "paper", "--scale", "smoke", "--task", "surrogate", "--experiments",
              "performance", "--repetitions", "1", "--formats", "png"]
    assert main([*common, "--out", str(base)]) == 0
    capsys.readouterr()
    assert main([*common, "--ablation", "stale-diversity", "--runs-from", str(base),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    # only MOFD's run is changed by the ablation, so only it runs; the others are linked
    assert "linked 2 finished run(s) the ablations leave unchanged" in printed
    assert "nsga2-flat-r0: ran" in printed and printed.count(": skipped") == 2
    for strategy in ("ga", "map-elites"):
        link = out / "runs" / "performance" / f"{strategy}-flat-r0"
        assert link.is_symlink() and not Path(link.readlink()).is_absolute()
        assert link.resolve() == (base / "runs" / "performance" / f"{strategy}-flat-r0").resolve()
    assert not (out / "runs" / "performance" / "nsga2-flat-r0").is_symlink()
    runs = pd.read_csv(out / "runs.csv")
    configs = [json.loads((out / "runs" / key / "config.json").read_text())
               for key in runs["key"]]
    assert sorted(c["strategy"] for c in configs) == ["ga", "map-elites", "nsga2"]
    for config in configs:
        stale = config["strategy_params"].get("stale_diversity")
        assert stale is (True if config["strategy"] == "nsga2" else None), config
    assert json.loads((out / "suite.json").read_text())["ablations"] == ["stale-diversity"]
    report = (out / "report.md").read_text()
    assert report.splitlines()[0].endswith(
        "with the original framework's defect `stale-diversity` switched on")
    assert "`stale-diversity` in MOFD: MOFD's diversity values appended" in report
    assert "Runs complete: 3 of 3; 450 evaluations; 2 of them linked from the suite" in report
    # one set of ablations per output directory; bad names and counts are one-line errors
    assert main(["bench", "paper", "--scale", "smoke", "--task", "surrogate",
                 "--experiments", "performance", "--out", str(out)]) == 1
    assert "ablations stale-diversity; use another --out" in capsys.readouterr().err
    assert main([*common, "--runs-from", str(base), "--out", str(tmp_path / "y")]) == 1
    assert "give --ablation" in capsys.readouterr().err
    for bad in (["--ablation", "glide"], ["--repetitions", "0"]):
        with pytest.raises(SystemExit):
            main(["bench", "paper", "--out", str(tmp_path / "x"), *bad])
    err = capsys.readouterr().err
    assert "unknown ablation(s) 'glide' (valid: stale-diversity, contact-erp-zero, " in err
    assert "expected a positive integer, got 0" in err
