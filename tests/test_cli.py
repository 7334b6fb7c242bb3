"""The qdmod command, run as a real subprocess."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

import qdmod


def qdmod_cmd(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "qdmod.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_run_writes_archive_population_metrics_and_config(tmp_path) -> None:
    out = tmp_path / "run"
    proc = qdmod_cmd("run", "--strategy", "qdsa", "--task", "arm", "--dim", "6",
                     "--evaluations", "2000", "--seed", "3", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    # stderr is a pipe: no progress bar, no \r redraws (see the terminal test below)
    assert "eval/s" not in proc.stderr and "\r" not in proc.stderr, proc.stderr
    assert "\r" not in proc.stdout
    metrics = pd.read_csv(out / "metrics.csv")
    assert metrics["evaluations"].iloc[-1] == 2000
    assert len(pd.read_csv(out / "archive.csv")) == metrics["num_elites"].iloc[-1]
    assert len(pd.read_csv(out / "population.csv")) == metrics["num_elites"].iloc[-1]
    config = json.loads((out / "config.json").read_text())
    assert config["strategy"] == "map-elites" and config["seed"] == 3
    assert config["task"]["dof"] == 6


def test_the_progress_bar_is_drawn_on_a_terminal_only(tmp_path) -> None:
    import fcntl
    import os
    import pty
    import struct
    import termios

    argv = ["run", "--task", "arm", "--dim", "4", "--evaluations", "400", "--batch-size", "100",
            "--init-size", "100", "--seed", "1", "--no-lineage"]
    # stderr a terminal (a pseudo-terminal's end), stdout a pipe
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # not 0 x 0
    proc = subprocess.Popen([sys.executable, "-m", "qdmod.cli", *argv, "--out",
                             str(tmp_path / "tty")], stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    drawn = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the child closed its end
            break
        if not chunk:
            break
        drawn += chunk
    os.close(master)
    stdout = proc.stdout.read().decode()
    assert proc.wait(timeout=300) == 0, drawn
    text = drawn.decode(errors="replace")
    assert "eval/s" in text and "best=" in text and "coverage=" in text and "\r" in text
    assert "\r" not in stdout and stdout.startswith("map-elites ran on arm")
    # the same run with --no-progress, or into a file: not a line of it
    with open(tmp_path / "log", "w") as log:
        done = subprocess.run([sys.executable, "-m", "qdmod.cli", *argv, "--out",
                               str(tmp_path / "file")], stdout=log, stderr=log, timeout=300)
    assert done.returncode == 0
    logged = (tmp_path / "log").read_text()
    assert "eval/s" not in logged and "\r" not in logged and "map-elites ran on arm" in logged


def _into_a_closed_pipe(*argv: str) -> tuple[int, str]:
    """``qdmod argv`` with its stdout a pipe whose reader has gone (``| head`` that ended)."""
    proc = subprocess.Popen([sys.executable, "-m", "qdmod.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # before the child (still importing) writes a byte
    err = proc.stderr.read()
    return proc.wait(timeout=300), err


def test_a_reader_that_goes_away_ends_the_command_quietly(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    code, err = _into_a_closed_pipe("run", "--task", "sphere", "--dim", "2", "--evaluations",
                                    "8", "--batch-size", "4", "--init-size", "4", "--seed", "1",
                                    "--out", str(out))
    # no "qdmod: error: [Errno 32] Broken pipe", no "Exception ignored ... BrokenPipeError"
    assert (code, err) == (1, ""), err
    assert (out / "manifest.json").is_file()  # the run itself was saved before it printed
    code, err = _into_a_closed_pipe("analyse", str(out), "--out", str(tmp_path / "report"),
                                    "--no-figures")
    assert (code, err) == (1, ""), err
    assert (tmp_path / "report" / "report.md").is_file()
    assert _into_a_closed_pipe("run", "--help") == (0, "")  # argparse drops it itself
    # A broken pipe that is not the output's (a worker's connection) is still an error.
    from qdmod.cli import main

    from helpers import registered_task

    def lost_worker(**params):
        raise BrokenPipeError(32, "Broken pipe (the connection to a worker)")

    with registered_task("lost-worker", lost_worker):
        assert main(["run", "--task", "lost-worker", "--out", str(tmp_path / "lost")]) == 1
    assert capsys.readouterr().err == \
        "qdmod: error: [Errno 32] Broken pipe (the connection to a worker)\n"


def test_bad_arguments_get_one_line(tmp_path, capsys) -> None:
    from qdmod.cli import main

    for args, expected, status in (
        (("run", "--strategy", "cmaes", "--out", str(tmp_path)), "unknown strategy 'cmaes'", 2),
        (("run", "--evaluations", "-5", "--out", str(tmp_path)), "positive integer", 2),
        (("run", "--task", "maze", "--out", str(tmp_path)), "invalid choice", 2),
        # the parser takes --dim 1; the sphere refuses it as the run starts
        (("run", "--task", "sphere", "--dim", "1", "--out", str(tmp_path)), "dim must be", 1),
    ):
        try:
            code = main(list(args))
        except SystemExit as exit_:
            code = exit_.code
        assert code == status, (args, code)
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0], lines


def test_usage_errors_exit_2_and_errors_while_running_exit_1(tmp_path) -> None:
    """What a script sees: 2 when the command line is wrong, 1 when the command failed."""
    out = tmp_path / "run"
    tiny = ["run", "--task", "sphere", "--dim", "2", "--evaluations", "8", "--batch-size", "4",
            "--init-size", "4", "--seed", "1", "--no-progress"]
    usage = [
        ("run", "--task", "sphere", "--evaluations", "ten", "--out", str(out)),
        ("run", "--task", "sphere", "--no-such-option", "--out", str(out)),
        ("resume",),
        ("frobnicate",),
    ]
    for argv in usage:
        proc = qdmod_cmd(*argv)
        assert proc.returncode == 2, (argv, proc.returncode, proc.stderr)
        assert proc.stderr.count("error: ") == 1, proc.stderr
    assert not out.exists()
    assert qdmod_cmd(*tiny, "--out", str(out)).returncode == 0
    (out / "metrics.csv").write_text("evaluations\n1\n")  # changed after the run wrote it
    runtime = [
        (("resume", str(tmp_path / "no-such-run")), "no checkpoint at"),
        ((*tiny, "--out", str(out)), "is not empty"),  # a finished run is there
        (("analyse", str(out), "--out", str(tmp_path / "report"), "--no-figures"),
         "metrics.csv has"),
        (("replay", str(tmp_path / "missing.json")), "no run folder or morphology file"),
    ]
    for argv, message in runtime:
        proc = qdmod_cmd(*argv)
        assert proc.returncode == 1, (argv, proc.returncode, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], (argv, proc.stderr)


def test_run_needs_a_task_and_lists_the_registered_ones(tmp_path, capsys) -> None:
    """No silent default (it was MAP-Elites on the 100-D sphere): a usage error naming the
    registered tasks, plugins included, and nothing written."""
    out = tmp_path / "run"
    proc = qdmod_cmd("run", "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == (
        "qdmod run: error: the following arguments are required: --task; --task is one of "
        "the registered tasks: arm, locomotion, sphere, surrogate-locomotion (alias "
        "surrogate) (see 'qdmod run --help')\n")
    assert not out.exists()
    from qdmod.cli import main

    from helpers import LineTask, registered_task

    with registered_task("line", LineTask), pytest.raises(SystemExit) as exit_:
        main(["run", "--evaluations", "10", "--out", str(out)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "registered tasks: arm, line, locomotion, sphere," in err, err
    assert not out.exists()


def _commands(parser, path=("qdmod",)):
    """Every (command path, parser) of the qdmod parser, sub-commands of sub-commands too."""
    import argparse

    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, (*path, name))


def test_every_option_has_help_and_help_shows_its_default() -> None:
    import argparse

    from qdmod.cli import build_parser

    checked = 0
    for path, parser in _commands(build_parser()):
        shown = " ".join(parser.format_help().split())  # unwrapped
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction | argparse._VersionAction |
                          argparse._SubParsersAction) or action.help == argparse.SUPPRESS:
                continue
            name = "/".join(action.option_strings) or action.dest
            assert action.help and action.help.strip(), f"{' '.join(path)} {name}: no help"
            default = action.default
            if action.option_strings and default not in (None, False, (), []) \
                    and "default" not in action.help:
                assert f"(default: {default})" in shown, (path, name, default)
                checked += 1
    assert checked >= 15, checked
    proc = qdmod_cmd("run", "--help")
    assert proc.returncode == 0, proc.stderr
    shown = " ".join(proc.stdout.split())
    for text in ("--evaluations EVALUATIONS the budget", "(default: 20000)",
                 "(default: map-elites)", "(default: 10)", "(default: the strategy's"):
        assert text in shown, text


def test_run_saves_a_rerun_recording_that_rerun_verifies(tmp_path) -> None:
    from pathlib import Path

    out = tmp_path / "run"
    proc = qdmod_cmd("run", "--task", "arm", "--dim", "4", "--evaluations", "1200",
                     "--seed", "1", "--no-progress", "--rerun-save", str(out / "r.rrd"),
                     "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rerun = Path(sys.executable).with_name("rerun")
    verify = subprocess.run([str(rerun), "rrd", "verify", str(out / "r.rrd")],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def test_view_of_a_directory_without_a_recording_is_one_line(tmp_path, capsys) -> None:
    from qdmod.cli import main

    assert main(["view", str(tmp_path)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "recording" in lines[0]


def test_a_budget_below_the_default_initial_population_is_a_one_line_warning(tmp_path) -> None:
    out = tmp_path / "run"
    proc = qdmod_cmd("run", "--task", "sphere", "--dim", "2", "--evaluations", "150",
                     "--no-progress", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    warning = [line for line in proc.stderr.splitlines() if "warning" in line]
    assert warning == ["qdmod: warning: evaluations=150 is smaller than map-elites's default "
                       "initial population of 1000: the initial population is 150"]
    assert pd.read_csv(out / "metrics.csv")["evaluations"].tolist() == [150]
    proc = qdmod_cmd("run", "--task", "sphere", "--dim", "2", "--evaluations", "150",
                     "--init-size", "400", "--no-progress", "--out", str(tmp_path / "r2"))
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1] == (
        "qdmod: error: evaluations=150 is smaller than map-elites's initial population "
        "(init_size=400): give at least 400 evaluations or a smaller init_size")


def test_run_makes_its_task_by_name_with_the_papers_parameters_on_the_robot_tasks() -> None:
    """``qdmod run``'s task options go to ``qdmod.tasks.make``; on the robot tasks the
    paper's parameters for the strategy come first (no run is started here)."""
    from qdmod.cli import build_parser, task_from_args
    from qdmod.paper import PAPER_TASK_PARAMS

    def task(*argv: str):
        return task_from_args(build_parser().parse_args(["run", *argv, "--out", "unused"]))

    assert task("--task", "arm", "--dim", "6").dof == 6
    assert task("--task", "arm").dof == 20 and task("--task", "sphere").dim == 100
    assert task("--task", "sphere", "--dim", "3", "--terrain", "wall").config() == \
        qdmod.tasks.make("sphere", dim=3).config()
    robot = task("--strategy", "qdsa", "--task", "locomotion", "--terrain", "ripple",
                 "--sim-seconds", "3", "--warmup-seconds", "0.5")
    assert type(robot).__name__ == "Locomotion" and robot.terrain == "ripple"
    assert (robot.sim_seconds, robot.warmup_seconds) == (3.0, 0.5)
    assert {k: getattr(robot.representation, k) for k in ("p_morph", "p_ctrl", "sigma")} == \
        PAPER_TASK_PARAMS["map-elites"]
    surrogate = task("--strategy", "sofo", "--task", "surrogate")
    assert type(surrogate).__name__ == "SurrogateLocomotion"
    assert surrogate.representation.p_morph == PAPER_TASK_PARAMS["ga"]["p_morph"]
    assert task("--strategy", "mofd", "--task", "surrogate-locomotion").config() == \
        qdmod.paper.paper_task("nsga2", "surrogate").config()


def _status(argv: list[str]) -> int:
    """``qdmod ARGV``'s exit status, run in this process (a usage error raises SystemExit)."""
    from qdmod.cli import main

    try:
        return main(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)


def test_workers_above_the_usable_cores_are_a_usage_error_naming_both(tmp_path,
                                                                       capsys) -> None:
    """Issue 29: ``--workers 10000`` only warned, and started about 90 processes."""
    from qdmod.cores import usable_cores

    cores = usable_cores()
    out = tmp_path / "run"
    for argv in (
        ["run", "--task", "sphere", "--out", str(out)],
        ["resume", str(out)],
        ["audit", str(out)],
        ["reevaluate", str(out)],
        ["bench", "paper", "--out", str(out)],
    ):
        for workers in (cores + 1, 10_000):
            assert _status([*argv, "--workers", str(workers)]) == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert err == [
                f"qdmod {argv[0]}{' paper' if argv[0] == 'bench' else ''}: error: argument "
                f"--workers: {workers} local worker processes are more than the {cores} CPU "
                f"core(s) this process can use; give --workers {cores} or fewer, or "
                f"--workers auto (see 'qdmod {argv[0]}"
                f"{' paper' if argv[0] == 'bench' else ''} --help')"], err
        for bad in ("0", "-3", "two", ""):
            assert _status([*argv, "--workers", bad]) == 2, (argv, bad)
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and "expected a positive integer or 'auto'" in err[0] \
                and repr(bad) in err[0], err
    assert not out.exists()


def test_workers_auto_is_the_usable_cores_and_a_scheduler_lifts_the_bound() -> None:
    from qdmod.cli import build_parser
    from qdmod.cores import check_workers_option, usable_cores

    parser = build_parser()
    for argv in (["run", "--task", "sphere", "--out", "x"], ["resume", "x"],
                 ["audit", "x"], ["reevaluate", "x"], ["bench", "paper", "--out", "x"]):
        args = parser.parse_args([*argv, "--workers", "auto"])
        assert args.workers == usable_cores()
        check_workers_option(args)  # as many as the cores: fine
    for argv in (["run", "--task", "sphere", "--out", "x"], ["resume", "x"],
                 ["bench", "paper", "--out", "x"]):
        # On a Dask cluster --workers is a hint of the chunks per batch, not this
        # machine's processes: docs/scaling.md runs --workers 64 on a batch host.
        args = parser.parse_args([*argv, "--workers", "64", "--scheduler", "tcp://h:8786"])
        check_workers_option(args)
        assert args.workers == 64


def test_a_run_with_workers_auto_uses_every_usable_core(tmp_path) -> None:
    from qdmod.cores import usable_cores

    out = tmp_path / "run"
    proc = qdmod_cmd("run", "--task", "sphere", "--dim", "2", "--evaluations", "20",
                     "--init-size", "10", "--batch-size", "10", "--workers", "auto",
                     "--no-lineage", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr
    assert json.loads((out / "config.json").read_text())["workers"] == usable_cores()


def test_a_budget_beyond_2_53_evaluations_is_refused_naming_the_limit(tmp_path,
                                                                      capsys) -> None:
    """Issue 29: ``--evaluations 99999999999999999999999`` was accepted."""
    from qdmod.run.arguments import MAX_EVALUATIONS

    assert MAX_EVALUATIONS == 2**53
    out = tmp_path / "run"
    for argv in (["run", "--task", "sphere", "--out", str(out)], ["resume", str(out)]):
        for budget in ("99999999999999999999999", str(2**53 + 1)):
            assert _status([*argv, "--evaluations", budget]) == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and f"argument --evaluations: expected at most " \
                f"{2**53} evaluations (2**53, so that every individual id stays exact), " \
                f"got {budget}" in err[0], err
    assert not out.exists()
    from qdmod.cli import build_parser

    args = build_parser().parse_args(["run", "--task", "sphere", "--out", "x",
                                      "--evaluations", str(2**53)])
    assert args.evaluations == 2**53  # the limit itself is a budget
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2), seed=1)
    with pytest.raises(ValueError, match=r"evaluations must be at most 9007199254740992 "
                                         r"\(2\*\*53, .*got 99999999999999999999999"):
        opt.run(99999999999999999999999)
    assert opt.evaluations == 0
