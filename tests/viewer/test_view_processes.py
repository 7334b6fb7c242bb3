"""The viewers qdmod starts, as real processes: analytics off, ended with ``qdmod view``
(SIGTERM, and SIGKILL through the parent-death signal), and a taken port never
streamed into. Uses the web viewer (``--web``), which needs no display."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import qdmod
from qdmod.viewer import RerunLogger
from qdmod.viewer.view import free_port, rerun_command, viewer_environment

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="reads the process tree from /proc (Linux)")

#: How long ``qdmod view`` may take to start its viewer (imports on a loaded machine).
START = 240.0
HOSTING = re.compile(r"Hosting a web-viewer at http://[^:]+:(\d+)")
CLI = "import sys; from qdmod.cli import main; sys.exit(main())"


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("view")
    path = directory / "recording.rrd"
    log = RerunLogger(save=path, min_interval=0.0, budget=None)
    with qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=3, resolution=6), seed=1,
                         callbacks=[log], run_dir=directory,
                         strategy_params={"batch_size": 6, "init_size": 6}) as opt:
        opt.run(24)
    log.close()
    return path


def parents() -> dict[int, int]:
    """pid -> parent pid of every live (not zombie) process."""
    found = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            state, ppid = stat.rsplit(")", 1)[1].split()[:2]
            if state != "Z":
                found[int(entry.name)] = int(ppid)
    return found


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid``."""
    tree = parents()
    found: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {child for child, parent in tree.items() if parent in frontier} - found
        found |= frontier
    return found


def alive(pids: set[int]) -> set[int]:
    """Those of ``pids`` still running (zombies count as ended)."""
    return pids & set(parents())


class Lines:
    """The lines a process writes to a pipe, collected by a thread."""

    def __init__(self, pipe: object) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(pipe,), daemon=True)
        self._thread.start()

    def _read(self, pipe: object) -> None:
        for line in pipe:  # type: ignore[attr-defined]
            self.lines.append(line)

    def wait_for(self, pattern: re.Pattern[str], process: subprocess.Popen[str],
                 timeout: float = START) -> re.Match[str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.lines:
                if found := pattern.search(line):
                    return found
            assert process.poll() is None, "".join(self.lines)
            time.sleep(0.2)
        raise AssertionError(f"no {pattern.pattern!r} within {timeout} s: {''.join(self.lines)}")


def clean_environment(home: Path) -> dict[str, str]:
    """A fresh home, analytics not turned off by the caller, no browser opened."""
    env = {key: value for key, value in os.environ.items()
           if key not in ("CI", "FORCE_RERUN_ANALYTICS")}
    home.mkdir()
    env.update(HOME=str(home), BROWSER="true", PYTHONPATH=os.getcwd())
    return env


@pytest.fixture
def started() -> Iterator[list[subprocess.Popen[str]]]:
    """Processes a test starts; their groups are ended whatever happens."""
    processes: list[subprocess.Popen[str]] = []
    yield processes
    for process in processes:
        for pid in descendants(process.pid) | {process.pid}:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        process.wait(timeout=30)


def test_viewers_get_analytics_off_unless_the_user_opted_in() -> None:
    assert viewer_environment({})["CI"] == "1"
    assert viewer_environment({"CI": "true"})["CI"] == "true"
    assert "CI" not in viewer_environment({"FORCE_RERUN_ANALYTICS": "1"})
    assert viewer_environment({"HOME": "/x"})["HOME"] == "/x"


def test_the_viewer_is_the_rerun_binary_not_its_python_wrapper() -> None:
    """rerun-sdk's ``rerun`` script starts the binary as a child and leaves it running
    when it is killed; qdmod starts the binary itself."""
    (command,) = rerun_command()
    with open(command, "rb") as binary:
        assert binary.read(2) != b"#!"


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGKILL])
def test_qdmod_view_ends_its_viewer_and_writes_no_analytics(
        stop: signal.Signals, recording: Path, tmp_path: Path,
        started: list[subprocess.Popen[str]]) -> None:
    """With a fresh home directory and neither ``CI`` nor ``FORCE_RERUN_ANALYTICS``:
    no analytics file; after SIGTERM to ``qdmod view`` no process it started is left
    (after SIGKILL, which it cannot handle, its viewer still gets SIGTERM)."""
    home = tmp_path / "home"
    view = subprocess.Popen([sys.executable, "-c", CLI, "view", str(recording), "--web"],
                            env=clean_environment(home), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    started.append(view)
    Lines(view.stderr).wait_for(HOSTING, view)
    children = descendants(view.pid)
    assert children, "the viewer runs as a child of qdmod view"
    view.send_signal(stop)
    status = view.wait(timeout=60)
    assert status == (128 + signal.SIGTERM if stop == signal.SIGTERM else -signal.SIGKILL)
    deadline = time.monotonic() + 10
    while alive(children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(children), "a process of qdmod view outlived it"
    written = [p for p in home.rglob("*") if "rerun" in p.parts]
    assert not written, f"Rerun wrote under the home directory: {written}"


def test_a_taken_port_is_never_streamed_into(recording: Path, tmp_path: Path,
                                            started: list[subprocess.Popen[str]]) -> None:
    """A viewer left running on the ports: the next one gets free ports and says so."""
    port, web_port = free_port(), free_port()
    env = clean_environment(tmp_path / "home")
    left = subprocess.Popen([*rerun_command(), str(recording), "--bind", "127.0.0.1",
                             "--port", str(port), "--web-viewer", "--web-viewer-port",
                             str(web_port)], env=viewer_environment(env),
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    started.append(left)
    Lines(left.stderr).wait_for(HOSTING, left, timeout=60)
    second = subprocess.Popen(
        [sys.executable, "-c", "import sys; from qdmod.viewer import open_viewer; "
         f"sys.exit(open_viewer({str(recording)!r}, web=True, port={port}, "
         f"web_port={web_port}))"],
        env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        text=True)
    started.append(second)
    lines = Lines(second.stderr)
    hosted = int(lines.wait_for(HOSTING, second).group(1))
    notes = [line for line in lines.lines if line.startswith("qdmod:")]
    assert notes[0].startswith(f"qdmod: port {port} (Rerun gRPC server) is taken")
    assert notes[1].startswith(f"qdmod: port {web_port} (web viewer) is taken")
    assert hosted != web_port
    second.send_signal(signal.SIGTERM)
    assert second.wait(timeout=60) == 128 + signal.SIGTERM
    assert left.poll() is None, "the viewer that was there is left alone"
