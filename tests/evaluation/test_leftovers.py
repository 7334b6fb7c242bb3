"""No leftovers: a SIGKILLed run's pool workers die with it; stale checkpoint temporaries go."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from qdmod.run.checkpoint_format import read_checkpoint, remove_stale_temporaries, write_checkpoint

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _stat(pid: int) -> tuple[int, str, str] | None:
    """(parent pid, state, start time) of a process, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "
    return int(fields[1]), fields[0], fields[19]


def _descendants(root: int) -> dict[int, str]:
    """The live descendants of ``root``, by pid, with their start times."""
    children: dict[int, list[int]] = {}
    starts = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (stat := _stat(int(entry.name))) is not None:
            if stat[1] != "Z":
                children.setdefault(stat[0], []).append(int(entry.name))
                starts[int(entry.name)] = stat[2]
    found, todo = {}, [root]
    while todo:
        for child in children.get(todo.pop(), []):
            found[child] = starts[child]
            todo.append(child)
    return found


def _alive(pid: int, start: str) -> bool:
    stat = _stat(pid)
    return stat is not None and stat[1] != "Z" and stat[2] == start


def test_pool_workers_die_with_a_sigkilled_main_process(tmp_path) -> None:
    run = subprocess.Popen(
        [sys.executable, "-m", "qdmod.cli", "run", "--task", "locomotion", "--sim-seconds",
         "1", "--warmup-seconds", "0.25", "--workers", "2", "--evaluations", "400",
         "--batch-size", "20", "--init-size", "20", "--no-progress",
         "--out", str(tmp_path / "run")],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    children: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and run.poll() is None:
            children = _descendants(run.pid)
            if len(children) >= 3:  # two workers and the resource tracker
                break
            time.sleep(0.2)
        assert run.poll() is None and len(children) >= 2, children
        time.sleep(1.0)  # the workers are evaluating
        children = _descendants(run.pid)
        os.kill(run.pid, signal.SIGKILL)
        run.wait(timeout=30)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(p, s) for p, s in children.items()):
            time.sleep(0.2)
        survivors = [pid for pid, start in children.items() if _alive(pid, start)]
        assert not survivors, f"{len(survivors)} of {len(children)} children outlived the run"
    finally:
        if run.poll() is None:
            run.kill()
            run.wait(timeout=30)
        for pid, start in children.items():  # clean up after a failure
            if _alive(pid, start):
                os.kill(pid, signal.SIGKILL)


def test_a_killed_writers_temporary_file_is_removed_on_the_next_start(tmp_path) -> None:
    # A writer killed mid-write leaves its temporary file (a real SIGKILLed process).
    dead = subprocess.Popen([sys.executable, "-c", "import os; print(os.getpid())"],
                            stdout=subprocess.PIPE, text=True)
    pid = int(dead.communicate()[0])
    stale = tmp_path / f".checkpoint-{pid}-abc123"
    stale.write_bytes(b"half a pickle")
    old_style = tmp_path / ".checkpoint-k2j4h1"  # before names held the pid
    old_style.write_bytes(b"half a pickle")
    os.utime(old_style, (1_000_000_000, 1_000_000_000))
    live = tmp_path / f".checkpoint-{os.getppid()}-def456"  # a live writer's: kept
    live.write_bytes(b"being written")
    other = tmp_path / ".checkpoint-notes.txt"  # new, no pid: kept
    other.write_text("not ours to judge")
    write_checkpoint(tmp_path / "checkpoint.pkl", {"x": 1})
    assert not stale.exists() and not old_style.exists()
    assert live.exists() and other.exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".checkpoint-")) \
        == sorted([live.name, other.name])
    # A resume (read_checkpoint) cleans up too.
    stale.write_bytes(b"half a pickle")
    assert read_checkpoint(tmp_path)["x"] == 1
    assert not stale.exists()
    assert remove_stale_temporaries(tmp_path / "missing") == []
