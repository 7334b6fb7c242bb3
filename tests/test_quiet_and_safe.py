"""Quiet and safe by default (issue 16, item 4), checked on real processes.

No ``pybullet build time`` banner; a warning for more workers than cores; ``qdmod view``
without a display says to use ``--web``; viewers listen on 127.0.0.1 unless ``--bind``
says otherwise; no Rerun analytics files from the test run; no temporary lineage
folder left behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from qdmod.cores import usable_cores

ROOT = Path(__file__).resolve().parents[1]
BANNER = "pybullet build time"


def qdmod_cmd(*args: str, env: dict[str, str] | None = None,
              timeout: float = 300) -> subprocess.CompletedProcess:
    """``qdmod ARGS`` in a subprocess (``python -m qdmod.cli``), its output as text."""
    return subprocess.run([sys.executable, "-m", "qdmod.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env, cwd=ROOT)


def without_display() -> dict[str, str]:
    """This environment without DISPLAY, WAYLAND_DISPLAY and WAYLAND_SOCKET."""
    return {k: v for k, v in os.environ.items()
            if k not in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")}


def test_importing_pybullet_alone_prints_the_banner() -> None:
    """The control: pybullet's C module does print the line the next test looks for."""
    done = subprocess.run([sys.executable, "-c", "import pybullet"], capture_output=True,
                          text=True, timeout=120)
    assert BANNER in done.stdout + done.stderr


def test_a_robot_run_with_worker_processes_prints_no_pybullet_banner(tmp_path: Path) -> None:
    out = tmp_path / "run"
    done = qdmod_cmd("run", "--task", "locomotion", "--evaluations", "4", "--init-size", "2",
                     "--batch-size", "2", "--sim-seconds", "0.2", "--warmup-seconds", "0",
                     "--workers", "2", "--seed", "1", "--no-progress", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert BANNER not in done.stdout and BANNER not in done.stderr
    assert "map-elites ran on locomotion: 4 evaluations" in done.stdout  # the rest is shown


@pytest.mark.parametrize("module", ["benchmarks.robot_eval", "benchmarks.solver_options"])
def test_the_benchmarks_that_import_pybullet_print_no_banner(module: str) -> None:
    """``qdmod bench perf`` runs them in its own process (their own pybullet imports)."""
    done = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert BANNER not in done.stdout and BANNER not in done.stderr


def test_output_inside_the_pybullet_import_block_other_than_the_banner_is_kept() -> None:
    code = textwrap.dedent("""
        import sys
        from qdmod.optional import optional_import
        with optional_import("pybullet", extra="robots", purpose="a test"):
            print("to stdout")
            print("to stderr", file=sys.stderr)
            import pybullet
        print("after")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "to stdout\nafter\n"
    assert done.stderr == "to stderr\n"


def test_more_workers_than_cores_is_one_usage_error_on_the_command_line(tmp_path) -> None:
    # Issue 29: the command line refuses them (it warned, and started the processes);
    # the library still only warns (the test below).
    cores = usable_cores()
    done = qdmod_cmd("run", "--task", "sphere", "--dim", "2", "--evaluations", "20",
                     "--init-size", "10", "--batch-size", "10", "--workers", str(cores + 1),
                     "--no-progress", "--no-lineage", "--out", str(tmp_path / "run"))
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        f"qdmod run: error: argument --workers: {cores + 1} local worker processes are "
        f"more than the {cores} CPU core(s) this process can use; give --workers {cores} or "
        f"fewer, or --workers auto (see 'qdmod run --help')"]
    assert not (tmp_path / "run").exists()


def test_resume_with_more_workers_than_cores_is_refused_and_auto_continues(
        tmp_path) -> None:
    cores = usable_cores()
    out = tmp_path / "run"
    done = qdmod_cmd("run", "--task", "sphere", "--dim", "2", "--evaluations", "20",
                     "--init-size", "10", "--batch-size", "10", "--checkpoint-every", "1",
                     "--no-progress", "--out", str(out))
    assert done.returncode == 0, done.stderr
    done = qdmod_cmd("resume", str(out), "--evaluations", "40", "--workers", str(cores + 1),
                     "--no-progress")
    assert done.returncode == 2
    assert len(done.stderr.splitlines()) == 1 and f"{cores + 1} local worker processes " \
        f"are more than the {cores} CPU core(s)" in done.stderr, done.stderr
    done = qdmod_cmd("resume", str(out), "--evaluations", "40", "--workers", "auto",
                     "--no-progress")
    assert done.returncode == 0, done.stderr
    assert not [line for line in done.stderr.splitlines() if "core" in line], done.stderr
    done = qdmod_cmd("resume", str(tmp_path / "missing"), "--workers", "auto")
    assert done.returncode == 1
    assert len(done.stderr.splitlines()) == 1 and "no such run folder" in done.stderr


def test_more_workers_than_cores_warns_at_the_callers_line_and_as_many_does_not() -> None:
    cores = usable_cores()
    code = textwrap.dedent(f"""
        import warnings
        import qdmod
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2), workers={cores})
            fine = len(caught)
            qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2), workers={cores + 3})
        print(fine, len(caught), caught[-1].filename, caught[-1].lineno, caught[-1].message)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    fine, count, filename, lineno, message = done.stdout.split(maxsplit=4)
    assert (fine, count, filename, lineno) == ("0", "1", "<string>", "8")
    assert message.startswith(f"workers={cores + 3} is more than the {cores} CPU core(s)")


def test_view_without_a_display_says_to_use_web(tmp_path: Path) -> None:
    recording = tmp_path / "run" / "recording.rrd"
    recording.parent.mkdir()
    recording.write_bytes(b"")
    done = qdmod_cmd("view", str(recording.parent), env=without_display(), timeout=60)
    assert done.returncode == 1
    assert done.stderr.splitlines() == [
        "qdmod: error: cannot open the native Rerun viewer: no display (neither DISPLAY nor "
        f"WAYLAND_DISPLAY is set); use 'qdmod view {recording.parent} --web' and open the "
        "address it prints in a browser"]
    assert "winit" not in done.stderr


def test_run_with_rerun_without_a_display_fails_before_writing_anything(tmp_path: Path) -> None:
    out = tmp_path / "run"
    done = qdmod_cmd("run", "--task", "sphere", "--evaluations", "10", "--rerun",
                     "--out", str(out), env=without_display(), timeout=60)
    assert done.returncode == 1
    assert len(done.stderr.splitlines()) == 1
    assert "--rerun needs a display" in done.stderr and "--web" in done.stderr
    assert not out.exists()


def test_bind_must_be_an_ip_address() -> None:
    done = qdmod_cmd("view", "x.rrd", "--bind", "everywhere", timeout=60)
    assert done.returncode == 2
    assert "expected an IP address" in done.stderr and len(done.stderr.splitlines()) == 1


def listening_addresses(root: psutil.Process, count: int, timeout: float) -> set[tuple[str, int]]:
    """The TCP addresses that ``root`` and its children listen on, once there are ``count``."""
    deadline = time.monotonic() + timeout
    found: set[tuple[str, int]] = set()
    while time.monotonic() < deadline and len(found) < count:
        time.sleep(0.2)
        try:
            processes = [root, *root.children(recursive=True)]
        except psutil.NoSuchProcess:
            break
        for process in processes:
            try:
                found |= {(c.laddr.ip, c.laddr.port) for c in process.net_connections("tcp")
                          if c.status == psutil.CONN_LISTEN}
            except psutil.NoSuchProcess:
                pass
    return found


@pytest.mark.parametrize("bind", [None, "0.0.0.0"])
def test_the_web_viewer_listens_on_127_0_0_1_unless_bind_says_otherwise(
        tmp_path: Path, bind: str | None) -> None:
    import rerun as rr

    recording = tmp_path / "recording.rrd"
    stream = rr.RecordingStream("qdmod-test")
    stream.save(str(recording))
    stream.log("x", rr.Scalars([1.0]))
    stream.flush()
    stream.disconnect()
    args = ["view", str(tmp_path), "--web", *([] if bind is None else ["--bind", bind])]
    viewer = subprocess.Popen([sys.executable, "-m", "qdmod.cli", *args], cwd=ROOT,
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, start_new_session=True)
    try:
        found = listening_addresses(psutil.Process(viewer.pid), 2, timeout=60)
    finally:
        os.killpg(viewer.pid, signal.SIGKILL)
        output = viewer.communicate(timeout=30)[0].decode(errors="replace")
    # the gRPC server (9876) and the web viewer's HTTP server (9090)
    assert {port for _, port in found} == {9876, 9090}, output
    assert {ip for ip, _ in found} == {bind or "127.0.0.1"}, output


def test_the_test_run_writes_no_rerun_analytics(tmp_path: Path) -> None:
    """tests/conftest.py sets CI, which rerun-sdk 0.41 reads as "analytics off"."""
    assert "CI" in os.environ and "FORCE_RERUN_ANALYTICS" not in os.environ
    home = tmp_path / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("XDG_")}
    env["HOME"] = str(home)
    rerun = Path(sys.executable).with_name("rerun")
    done = subprocess.run([str(rerun), "analytics", "config"], env=env, capture_output=True,
                          text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    assert "Welcome to Rerun" not in done.stdout + done.stderr
    assert not [p for p in home.rglob("*") if p.is_file()]  # no analytics.json, no events


TEMPORARY_RUN = """
import glob, os, sys, tempfile
import qdmod

opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2), seed=1,
                      strategy_params={"init_size": 20, "batch_size": 20})
result = opt.run(60, progress=False)
print(len(glob.glob(os.path.join(tempfile.gettempdir(), "qdmod-run-*", "lineage.sqlite"))))
if sys.argv[1] == "close":
    opt.close()
"""


@pytest.mark.parametrize("close", ["close", "no-close"])
def test_a_run_without_run_dir_leaves_no_temporary_folder(tmp_path: Path, close: str) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    done = subprocess.run([sys.executable, "-c", TEMPORARY_RUN, close], cwd=ROOT,
                          env={**os.environ, "TMPDIR": str(tmp)}, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1"]  # the lineage was in a temporary folder
    assert list(tmp.iterdir()) == []


def free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_spawn_viewer_without_a_display_is_one_clear_error(monkeypatch) -> None:
    from qdmod.viewer import NoDisplayError, spawn_viewer

    for name in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(name, raising=False)
    with pytest.raises(NoDisplayError, match=r"no display .*qdmod view RUN --web"):
        spawn_viewer(free_port())


def test_spawn_viewer_says_when_the_viewer_exits_before_listening(monkeypatch,
                                                                   tmp_path) -> None:
    """A viewer that exits at once (here a ``rerun`` that fails with status 3, given as
    ``RERUN_CLI_PATH``, which qdmod prefers to the binary rerun-sdk ships, as Rerun does).

    The real viewer, given a DISPLAY without an X server, listens on its port before its
    window fails, so whether it exits "before listening" is a race; this one always does.
    """
    from qdmod.viewer import spawn_viewer

    failing = tmp_path / "rerun"
    failing.write_text("#!/bin/sh\nexit 3\n")
    failing.chmod(0o755)
    monkeypatch.setenv("RERUN_CLI_PATH", str(failing))
    monkeypatch.setenv("DISPLAY", ":97")
    port = free_port()
    with pytest.raises(RuntimeError, match=rf"exited with status 3 before listening on "
                                           rf"127.0.0.1:{port}"):
        spawn_viewer(port, timeout=60)
