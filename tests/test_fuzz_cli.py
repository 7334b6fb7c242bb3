"""Fuzzing the ``qdmod`` command's arguments: bad input is one error line, exit 2 or 1.

For ``run``, ``resume``, ``analyse`` and ``replay``, wrong types, negative numbers,
NaN, unknown names, missing and non-run directories must end with a single
``qdmod: error: ...`` (or ``qdmod COMMAND: error: ...``) line on stderr, never a Python
traceback, and must not start a run. The exit status is 2 for what the parser refuses
(a usage error) and 1 for what fails once the command runs (a directory that holds no
run, a value the task refuses). Only arguments that fail validation are
fuzzed (valid ones are filtered out), so no example can start a long run.
"""

from __future__ import annotations

import math
import pickle
import re
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qdmod
from qdmod.cli import main
from qdmod.strategies import available_strategies

FUZZ = settings(max_examples=100, deadline=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

ONE_LINE_ERROR = re.compile(r"^qdmod( [a-z]+)?: error: \S.*$")


#: The exit status of a usage error (the parser's) and of an error while running.
USAGE, RUNTIME = 2, 1


def fails_cleanly(argv: list[str], capsys: pytest.CaptureFixture[str],
                  status: int = USAGE) -> str:
    """Runs ``qdmod argv``; asserts exit ``status`` and one error line; returns the line."""
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's own errors
        code = exit_.code
    captured = capsys.readouterr()
    assert code == status, (argv, code, captured.err)
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    lines = captured.err.strip("\n").split("\n")
    assert len(lines) == 1 and ONE_LINE_ERROR.match(lines[0]), (argv, captured.err)
    return lines[0]


# --------------------------------------------------------------------------- oracles


def _is_int_at_least(text: str, minimum: int) -> bool:
    try:
        return int(text) >= minimum
    except ValueError:
        return False


def _is_seconds(text: str) -> bool:
    try:
        value = float(text)
    except ValueError:
        return False
    return math.isfinite(value) and value >= 0


def _names() -> set[str]:
    known = available_strategies()
    return set(known) | {alias for aliases in known.values() for alias in aliases}


numbers_as_text = st.one_of(
    st.sampled_from(["nan", "NaN", "inf", "-inf", "1e400", "-1", "-0.5", "0", "1.5", "2.0",
                     "1e3", "0x10", "ten", "", " ", "--", "-", "1_000x", "None", "[]"]),
    st.integers(-(10**30), 0).map(str),
    st.floats(allow_nan=True).map(repr),
    st.text(max_size=6),
)


def bad_int(minimum: int) -> st.SearchStrategy[str]:
    """Text that is not an integer of at least ``minimum``."""
    return numbers_as_text.filter(lambda t: not _is_int_at_least(t, minimum))


bad_seconds = numbers_as_text.filter(lambda t: not _is_seconds(t))
bad_strategy = st.text(max_size=10).filter(
    lambda t: t.strip().lower().replace("_", "-") not in _names())


def _not_one_of(choices: tuple[str, ...]) -> st.SearchStrategy[str]:
    return st.text(max_size=10).filter(lambda t: t not in choices)


# A tiny run: what every fuzzed `run` starts from before one argument is broken.
def tiny_run(out: Path) -> list[str]:
    return ["run", "--task", "sphere", "--dim", "2", "--evaluations", "4", "--batch-size",
            "2", "--init-size", "2", "--seed", "0", "--no-progress", "--no-lineage",
            "--out", str(out)]


RUN_ARGUMENTS: dict[str, st.SearchStrategy[str]] = {
    "--strategy": bad_strategy,
    "--task": _not_one_of(("sphere", "arm", "locomotion", "surrogate")),
    "--dim": bad_int(1),
    "--terrain": _not_one_of(("flat", "wall", "ripple")),
    "--sim-seconds": bad_seconds,
    "--warmup-seconds": bad_seconds,
    "--evaluations": bad_int(1),
    "--batch-size": bad_int(1),
    "--init-size": bad_int(1),
    "--seed": bad_int(0),
    "--workers": bad_int(1),
    "--checkpoint-every": bad_int(1),
}


@FUZZ
@given(option=st.sampled_from(sorted(RUN_ARGUMENTS)), data=st.data())
def test_run_with_one_bad_argument_exits_2_with_one_error_line(
        option: str, data: st.DataObject, capsys: pytest.CaptureFixture[str]) -> None:
    value = data.draw(RUN_ARGUMENTS[option])
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        line = fails_cleanly([*tiny_run(out), f"{option}={value}"], capsys)
        assert option in line or "unknown strategy" in line, line
        assert not out.exists(), "a rejected run wrote its output directory"


@pytest.mark.parametrize("extra, message, status", [
    (["--dim", "1"], r"dim must be an integer >= 2, got 1", RUNTIME),  # the sphere's check
    (["--strategy", "ga"], r"elitism must be an integer between 0 and init_size=2", RUNTIME),
    (["--task", "arm", "--dim", "0"], r"--dim: expected a positive integer, got 0", USAGE),
    (["--out", ""], r"--out: expected a path", USAGE),
    (["--no-such-option"], r"unrecognized arguments", USAGE),
    (["--evaluations"], r"--evaluations: expected one argument", USAGE),
    (["--rerun-save", ""], r"--rerun-save: expected a path", USAGE),
])
def test_run_arguments_that_fail_in_parsing_exit_2_in_validation_1(
        extra: list[str], message: str, status: int, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    line = fails_cleanly([*tiny_run(tmp_path / "out"), *extra], capsys, status)
    assert re.search(message, line), line
    assert not (tmp_path / "out").exists()


def test_run_into_an_existing_file_exits_2_before_evaluating(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    line = fails_cleanly([*tiny_run(blocker)], capsys)
    assert "--out" in line and "is not a directory" in line
    assert blocker.read_text() == "not a directory"


def test_run_without_out_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    line = fails_cleanly(["run", "--task", "sphere"], capsys)
    assert "--out" in line


# --------------------------------------------------------------------------- directories


@pytest.fixture(scope="module")
def places(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Paths that are not usable run directories, and a real (sphere) run."""
    root = tmp_path_factory.mktemp("places")
    (root / "empty").mkdir()
    (root / "a-file").write_text("hello")
    (root / "garbage").mkdir()
    (root / "garbage" / "checkpoint.npz").write_bytes(b"PK\x03\x04garbage")
    (root / "garbage" / "metrics.csv").write_text("")
    (root / "garbage" / "config.json").write_text("{not json")
    (root / "garbage" / "lineage.sqlite").write_bytes(b"SQLite format 2\x00junk")
    (root / "wrong-pickle").mkdir()
    (root / "wrong-pickle" / "checkpoint.pkl").write_bytes(
        pickle.dumps({"format": "qdmod.checkpoint", "version": 1, "task": "sphere"}))
    (root / "morphology.json").write_text('{"format": "qdmod.morphology", "version": 1}')
    sphere_run = root / "sphere-run"
    assert main(["run", "--task", "sphere", "--dim", "2", "--evaluations", "8",
                 "--batch-size", "4", "--init-size", "4", "--seed", "1", "--no-progress",
                 "--out", str(sphere_run)]) == 0
    robot_run = root / "robot-run"
    task = qdmod.robots.Locomotion(sim_seconds=0.2, warmup_seconds=0.0)
    opt = qdmod.Optimizer("map-elites", task, seed=1, run_dir=robot_run,
                          strategy_params={"init_size": 3, "batch_size": 3})
    opt.run(3).save(robot_run)
    opt.close()
    return {"missing": root / "no" / "such" / "dir", "empty": root / "empty",
            "file": root / "a-file", "garbage": root / "garbage",
            "wrong-pickle": root / "wrong-pickle", "morphology": root / "morphology.json",
            "sphere-run": sphere_run, "robot-run": robot_run}


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` and its content."""
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


NOT_RESUMABLE = ["missing", "empty", "file", "garbage", "wrong-pickle", "morphology",
                 "robot-run"]
NOT_ANALYSABLE = ["missing", "empty", "file", "garbage", "wrong-pickle", "morphology"]
NOT_REPLAYABLE = ["missing", "empty", "garbage", "wrong-pickle", "morphology",
                  "sphere-run", "file"]


@FUZZ
@given(place=st.sampled_from(NOT_RESUMABLE),
       options=st.lists(st.sampled_from(["--evaluations", "--workers"]), max_size=2,
                        unique=True),
       data=st.data())
def test_resume_of_a_non_resumable_directory_exits_1_or_2_for_a_bad_option(
        place: str, options: list[str], data: st.DataObject, places: dict[str, Path],
        capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["resume", str(places[place]), "--no-progress"]
    status = RUNTIME
    for option in options:  # valid values, or not
        # --workers: at most the usable cores, or auto (issue 29)
        valid = ["5", "1"] if option == "--evaluations" else ["1", "auto"]
        value = data.draw(st.sampled_from(valid) | bad_int(1))
        argv.append(f"{option}={value}")
        if value not in valid and not _is_int_at_least(value, 1):
            status = USAGE
    before = snapshot(places["empty"].parent)
    fails_cleanly(argv, capsys, status)
    assert snapshot(places["empty"].parent) == before


@pytest.mark.parametrize("place, message", [
    ("missing", r"no checkpoint at .*no/such/dir"),
    ("empty", r"no checkpoint at .*empty/checkpoint\.npz"),
    ("garbage", r"checkpoint .*garbage/checkpoint\.npz is corrupt"),
    ("wrong-pickle", r"checkpoint .*wrong-pickle/checkpoint\.pkl is a pickle .*"
                     r"--trust-checkpoint\)$"),
    ("robot-run", r"no checkpoint at .*robot-run/checkpoint\.npz"),
])
def test_resume_errors_name_the_checkpoint(place: str, message: str,
                                           places: dict[str, Path],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    line = fails_cleanly(["resume", str(places[place])], capsys, RUNTIME)
    assert line.startswith("qdmod: error: ") and re.search(message, line), line


def test_a_trusted_pickle_is_read_and_its_content_checked(
        places: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    line = fails_cleanly(["resume", str(places["wrong-pickle"]), "--trust-checkpoint"], capsys,
                         RUNTIME)
    assert re.search(r"checkpoint\.pkl is not a usable qdmod checkpoint: it has no "
                     r"'strategy'", line), line


@FUZZ
@given(bad=st.lists(st.sampled_from(NOT_ANALYSABLE), min_size=1, max_size=3),
       good=st.sampled_from(["sphere-run", None]))
def test_analyse_of_non_run_directories_exits_2_or_1_for_a_broken_run(
        bad: list[str], good: str | None, places: dict[str, Path],
        capsys: pytest.CaptureFixture[str]) -> None:
    # The parser refuses a folder without metrics.csv; "garbage" has one (empty), which
    # only reading it finds out.
    status = RUNTIME if set(bad) == {"garbage"} else USAGE
    with tempfile.TemporaryDirectory() as tmp:
        runs = [str(places[p]) for p in bad] + ([str(places[good])] if good else [])
        fails_cleanly(["analyse", *runs, "--out", str(Path(tmp) / "report")], capsys, status)


@FUZZ
@given(place=st.sampled_from(NOT_REPLAYABLE), data=st.data())
def test_replay_of_a_non_replayable_source_exits_1_or_2_for_a_bad_option(
        place: str, data: st.DataObject, places: dict[str, Path],
        capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["replay", str(places[place])]
    status = RUNTIME
    option = data.draw(st.sampled_from([None, "--id", "--fps", "--width", "--height",
                                        "--terrain"]))
    if option == "--terrain":
        terrain = data.draw(st.sampled_from(['flat', 'moon', '']))
        argv.append(f"--terrain={terrain}")
        status = RUNTIME if terrain == "flat" else USAGE
    elif option is not None:
        minimum = 0 if option == "--id" else 1
        value = data.draw(st.sampled_from(['3']) | bad_int(minimum))
        argv.append(f"{option}={value}")
        status = RUNTIME if _is_int_at_least(value, minimum) else USAGE
    with tempfile.TemporaryDirectory() as tmp:
        argv += ["--out", str(Path(tmp) / "replay.gif")]
        fails_cleanly(argv, capsys, status)
        assert not (Path(tmp) / "replay.gif").exists()


@FUZZ
@given(ident=st.one_of(st.integers(3, 10**30).map(str), bad_int(0)),
       option=st.sampled_from(["--fps", "--width", "--height", None]))
def test_replay_of_an_unknown_individual_or_bad_option_exits_2(
        ident: str, option: str | None, places: dict[str, Path],
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    argv = ["replay", str(places["robot-run"]), f"--id={ident}"]
    if option is not None:
        argv.append(f"{option}=0")
    unknown = option is None and _is_int_at_least(ident, 0)  # parsed; not in the lineage
    line = fails_cleanly([*argv, "--out", str(tmp_path / "replay.gif")], capsys,
                         RUNTIME if unknown else USAGE)
    if option is None and _is_int_at_least(ident, 0):
        assert f"--id {int(ident)}: no such individual" in line, line


def _asks_for_help(word: str) -> bool:
    return word.startswith("-h") or (len(word) > 2 and "--help".startswith(word.split("=")[0]))


words = st.one_of(st.text(max_size=8), st.sampled_from(
    ["--out", "--evaluations", "--id", "--seed", "-1", "nan", "--", "=", "--dim=x", "\n"]))


@FUZZ
@given(argv=st.lists(words, max_size=5).filter(lambda ws: not any(map(_asks_for_help, ws))))
def test_any_argument_list_gives_one_error_line_never_a_traceback(
        argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """Random words after each command, then an unknown option so nothing ever starts."""
    for command in ("run", "resume", "analyse", "replay"):
        fails_cleanly([command, *argv, "--definitely-not-an-option"], capsys)


def _help_exits_0(command: str, capsys: pytest.CaptureFixture[str]) -> Any:
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    return info.value.code, capsys.readouterr().out


def test_help_of_each_fuzzed_command_still_works(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("run", "resume", "analyse", "replay"):
        code, out = _help_exits_0(command, capsys)
        assert code == 0 and out.startswith("usage: qdmod " + command)
