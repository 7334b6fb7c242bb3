"""``qdmod bench perf``: the table's structure on a cheap subset (no timed assertions)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.measurement import Measurement, at_least, at_most, near
from benchmarks.parts import PARTS
from benchmarks.table import markdown, measurements_frame
from qdmod.cli import main

#: A cheap subset: 3 sphere iterations, one 2-module robot on flat ground, a 2000-
#: evaluation arm run for the ancestry metrics.
CHEAP = ["bench", "perf", "--quick", "--only", "ancestry,sphere,robot", "--iterations", "3",
         "--robots", "1", "--sim-seconds", "0.5", "--terrains", "flat", "--cases", "2/1",
         "--evaluations", "2000", "--repeats", "1"]
#: Rows whose value is a difference of two noisy times, so may be negative.
SIGNED = ("lineage recording",)


def run(argv: list[str]) -> tuple[int, str, str]:
    """``qdmod.cli.main(argv)``: (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def cheap_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, pd.DataFrame]:
    path = tmp_path_factory.mktemp("perf") / "perf.csv"
    status, out, _ = run([*CHEAP, "--out", str(path)])
    return status, out, pd.read_csv(path, comment="#")


def test_cheap_subset_has_the_expected_rows(cheap_run) -> None:
    status, _, table = cheap_run
    assert status == 0
    assert list(table.columns) == ["part", "measurement", "value", "unit", "target", "ratio",
                                   "within_target"]
    assert list(table["part"].unique()) == ["robot", "sphere", "ancestry"]  # suite order
    counts = table["part"].value_counts()
    assert counts["robot"] == 4 and counts["sphere"] == 9 and counts["ancestry"] == 8
    robot = table.loc[table["part"] == "robot", "measurement"]
    assert robot.str.contains(r"2 modules, 1 servo \(realised\), flat \(1 robot, 0.5\+2 s").all()
    assert {m.split(":")[0] for m in robot} == {
        "evaluation wall time", "physics step", "build + remove robot",
        "Python overhead over stepSimulation"}
    sphere = table.loc[table["part"] == "sphere", "measurement"]
    assert sphere.str.contains("100-D sphere, 3 iterations x 540").all()
    assert sphere.str.startswith("time qdmod / raw pyribs").any()
    assert sphere.str.startswith("time qdmod with lineage / raw pyribs").any()
    ancestry = table.loc[table["part"] == "ancestry", "measurement"]
    assert ancestry.str.contains("2000 recorded individuals").iloc[3:].all()


def test_values_are_finite_and_positive(cheap_run) -> None:
    _, _, table = cheap_run
    assert table["value"].map(math.isfinite).all()
    unsigned = ~table["measurement"].str.startswith(SIGNED)
    assert (table.loc[unsigned, "value"] > 0).all(), table.loc[unsigned & (table["value"] <= 0)]
    judged = table["target"].notna()
    assert judged.sum() >= 4  # qdmod / pyribs, lineage cost, scores, population_ancestry
    assert table.loc[judged, "ratio"].map(math.isfinite).all()
    assert table.loc[judged, "within_target"].isin([True, False]).all()
    assert table.loc[~judged, ["ratio", "within_target"]].isna().all().all()


def test_prints_a_header_and_one_markdown_table(cheap_run) -> None:
    _, out, table = cheap_run
    lines = out.splitlines()
    header = lines[0]
    for name in ("qdmod", "pybullet", "ribs", "numpy"):
        assert f"{name} " in header
    assert "CPUs" in header and "quick sizes" in header
    rows = [line for line in lines if line.startswith("|")]
    assert rows[0].split("|")[1].strip() == "part"
    assert len(rows) == 2 + len(table)  # header, rule, one line per measurement
    assert f"of {table['target'].notna().sum()} targets met" in out


def test_the_physics_part_audits_random_robots_and_evolved_elites(tmp_path) -> None:
    path = tmp_path / "physics.csv"
    status, _, _ = run(["bench", "perf", "--quick", "--only", "physics", "--robots", "1",
                        "--evaluations", "120", "--sim-seconds", "0.5", "--still-robots", "2",
                        "--out", str(path)])
    assert status == 0
    table = pd.read_csv(path, comment="#")
    assert set(table["part"]) == {"physics"}
    sources = {m.split(": ")[1].split(" (")[0] for m in table["measurement"]}
    assert sources == {"random robots, 20+2 s", "MAP-Elites elites, 0.5+2 s",
                       "still random robots, 10 s settle + 40 s"}
    passed = table[table["measurement"].str.contains("check passed")]
    assert len(passed) == 6 and passed["value"].between(0, 100).all()   # 3 checks x 2
    assert (passed["target"] == ">= 100").all()
    worst = table[table["measurement"].str.startswith("worst")]
    assert len(worst) == 7 and (worst["value"] >= 0).all() and worst["target"].notna().all()
    verdicts = table[table["measurement"].str.startswith("audit verdict")]
    assert len(verdicts) == 10          # five verdicts, random robots and elites
    for source in ("random robots", "MAP-Elites elites"):
        shares = verdicts[verdicts["measurement"].str.contains(source)]["value"]
        assert shares.sum() == pytest.approx(100)
    reproduced = table[table["measurement"].str.contains("fresh starts")]
    assert len(reproduced) == 1 and reproduced["value"].between(0, 100).all()
    assert (reproduced["target"] == ">= 90").all()


def test_markdown_out_file(tmp_path) -> None:
    path = tmp_path / "perf.md"
    status, _, _ = run(["bench", "perf", "--only", "sphere", "--iterations", "1",
                        "--repeats", "1", "--out", str(path)])
    assert status == 0
    text = path.read_text()
    assert text.startswith("qdmod bench perf (default sizes)")
    assert "| sphere " in text and "1 iterations x 540" in text


@pytest.mark.parametrize(("option", "value", "expected"), [
    ("--only", "nonsense", "unknown part 'nonsense'"),
    ("--only", "sphere,robots", "unknown part 'robots'"),
    ("--out", "table.txt", "FILE.csv or FILE.md"),
    ("--repeats", "0", "positive integer"),
])
def test_bad_options_are_a_one_line_error(capsys, option, value, expected) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "perf", option, value])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0]


def test_a_failing_part_is_reported_and_the_others_kept(monkeypatch) -> None:
    def broken(sizes):
        raise RuntimeError("no physics today")

    monkeypatch.setitem(PARTS, "robot", dataclasses.replace(PARTS["robot"], measure=broken))
    status, out, err = run(["bench", "perf", "--only", "robot,sphere", "--iterations", "1",
                            "--repeats", "1"])
    assert status == 1
    assert "robot failed: RuntimeError: no physics today" in err
    assert "| sphere " in out and "failed parts: robot" in out


def test_targets_and_table_formatting() -> None:
    rows = [Measurement("x", "a", 2.0, "s", at_most(1.5)),
            Measurement("x", "b|c", 2.0, "x", at_least(1.8)),
            Measurement("x", "d", 1.04, "x", near(1.0, 0.05)),
            Measurement("x", "e", 12345.678, "ms")]
    frame = measurements_frame(rows)
    assert frame["within_target"].tolist() == [False, True, True, None]
    assert frame["target"].tolist() == ["<= 1.5", ">= 1.8", "1 ± 5%", ""]
    assert frame["ratio"].iloc[0] == pytest.approx(2 / 1.5)
    text = markdown(frame)
    assert "b\\|c" in text and "12346" in text and "| no " in text
    assert len({len(line) for line in text.splitlines()}) == 1  # aligned columns


def test_qdmod_bench_perf_runs_the_checkouts_suite_and_says_so_without_one(
        monkeypatch, tmp_path, capsys) -> None:
    from qdmod.paper import bench_command

    suite = bench_command.performance_suite()
    assert suite is not None
    assert Path(suite.__file__).resolve() == \
        Path(__file__).resolve().parents[2] / "benchmarks" / "suite.py"
    # An installed qdmod without a checkout beside it: a one-line error, exit status 1.
    monkeypatch.setattr(bench_command, "SOURCE_ROOT", tmp_path)
    assert bench_command.performance_suite() is None
    assert main(["bench", "perf", "--quick"]) == 1
    err = capsys.readouterr().err
    assert "the performance suite lives in benchmarks/ of a qdmod source checkout" in err


def test_the_engines_part_times_both_engines_on_the_same_robots(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    path = tmp_path / "engines.csv"
    status, _, _ = run(["bench", "perf", "--quick", "--only", "engines", "--cases", "2/1",
                        "--robots", "1", "--sim-seconds", "0.5", "--repeats", "1",
                        "--out", str(path)])
    assert status == 0
    table = pd.read_csv(path, comment="#")
    assert list(table["part"]) == ["engines"] * 3
    names = [m.split(":")[0] for m in table["measurement"]]
    assert names == ["PyBullet physics step", "MuJoCo physics step",
                     "PyBullet / MuJoCo time per evaluation"]
    assert table["measurement"].str.contains(
        r"^[^:]+: 2 modules, 1 servo \(realised\), flat, 1 robots, 0.5\+2 s").all()
    pybullet, mujoco, ratio = table["value"]
    assert ratio == pytest.approx(pybullet / mujoco)  # one robot: the ratio of the two
    assert table["target"].isna().all()  # judged at 10/5 only
