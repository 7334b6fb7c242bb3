"""No leftovers: a SIGKILLed run's pool workers die with it; stale checkpoint temporaries go.

The workers die with it even when it is killed while they start up (issue 29): their
first code is the parent-death guard (:mod:`qdmod.evaluation.worker_start`), before any
import. Issue 29 asks that no worker outlive a SIGKILL by more than 2 s: the tests poll
with that deadline.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from qdmod.evaluation.pool import WORKER_START, new_pool
from qdmod.run.checkpoint_format import read_checkpoint, remove_stale_temporaries, write_checkpoint

#: Issue 29: no worker outlives a SIGKILL of its parent by more than this (seconds).
OUTLIVES_AT_MOST = 2.0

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


def _gone_within(processes: dict[int, str], killed_at: float) -> list[int]:
    """Polls until every process is gone or :data:`OUTLIVES_AT_MOST` after the kill.

    Returns the survivors (a zombie is gone: it runs nothing and holds no memory).
    """
    while time.monotonic() < killed_at + OUTLIVES_AT_MOST and \
            any(_alive(p, s) for p, s in processes.items()):
        time.sleep(0.02)
    return [pid for pid, start in processes.items() if _alive(pid, start)]


def _kill_all(processes: dict[int, str]) -> None:
    """Clean-up after a failure: kills the survivors among ``processes``."""
    for pid, start in processes.items():
        if _alive(pid, start):
            os.kill(pid, signal.SIGKILL)


#: A script whose spawned workers take minutes to start up (as the imports of a robot
#: run's workers do on a loaded machine): each worker imports the script, whose top
#: level, in a worker, writes the worker's pid and sleeps.
SLOW_START = """
import os
import time
from pathlib import Path

if __name__ == "__mp_main__":  # a spawned worker importing this script as it starts up
    (Path({pids!r}) / str(os.getpid())).touch()
    time.sleep(300)
if __name__ == "__main__":
    import numpy as np

    import qdmod
    from qdmod.evaluation.evaluator import Evaluator

    with Evaluator(qdmod.tasks.Sphere(dim=2), workers=2) as evaluator:
        evaluator.evaluate(np.zeros((8, 2)))
"""


def test_workers_sigkilled_with_their_parent_during_start_up_are_gone_within_2_s(
        tmp_path) -> None:
    """The guard is installed before the workers' start-up: the kernel kills them at once.

    With the guard in the pool's initializer (before issue 29) they ran on for the
    whole start-up (300 s here; minutes for 100 workers importing on 2 cores).
    """
    pids = tmp_path / "pids"
    pids.mkdir()
    script = tmp_path / "slow_start.py"
    script.write_text(SLOW_START.format(pids=str(pids)))
    parent = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              start_new_session=True)
    workers: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and parent.poll() is None \
                and len(list(pids.iterdir())) < 2:
            time.sleep(0.1)
        assert parent.poll() is None, parent.communicate()[1].decode()
        for entry in pids.iterdir():
            stat = _stat(int(entry.name))
            assert stat is not None and stat[0] == parent.pid, (entry.name, stat)
            workers[int(entry.name)] = stat[2]
        assert len(workers) == 2, workers
        os.kill(parent.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        parent.wait(timeout=30)
        survivors = _gone_within(workers, killed_at)
        assert not survivors, f"{len(survivors)} of 2 workers outlived their parent by " \
                              f"{OUTLIVES_AT_MOST} s"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=30)
        _kill_all(workers)


def _pool_workers(parent: int) -> dict[int, str]:
    """The live pool workers ``parent`` started, by pid, with their start times."""
    found = {}
    for pid, start in _descendants(parent).items():
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        stat = _stat(pid)
        if b"--multiprocessing-fork" in cmdline and stat is not None and stat[0] == parent:
            found[pid] = start
    return found


def test_a_run_sigkilled_while_its_workers_import_leaves_none_after_2_s(tmp_path) -> None:
    """``qdmod run --workers 2`` killed as soon as its two workers exist, as they import.

    Their imports (qdmod, NumPy) take seconds; before issue 29 the workers ran through
    them, and only then found their parent dead.
    """
    run = subprocess.Popen(
        [sys.executable, "-m", "qdmod.cli", "run", "--task", "sphere", "--dim", "2",
         "--workers", "2", "--evaluations", "400", "--batch-size", "20", "--init-size",
         "20", "--no-progress", "--no-lineage", "--out", str(tmp_path / "run")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    workers: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and run.poll() is None and len(workers) < 2:
            workers = _pool_workers(run.pid)
            time.sleep(0.01)
        assert run.poll() is None and len(workers) == 2, (workers, run.poll())
        os.kill(run.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        run.wait(timeout=30)
        survivors = _gone_within(workers, killed_at)
        assert not survivors, f"{len(survivors)} of 2 workers outlived the run by " \
                              f"{OUTLIVES_AT_MOST} s"
    finally:
        if run.poll() is None:
            run.kill()
            run.wait(timeout=30)
        _kill_all(workers)


def test_a_pool_worker_runs_the_guard_first_and_it_imports_nothing_of_qdmod() -> None:
    """A pool worker's command line loads worker_start.py by path and calls it first;
    loading it and installing the guard imports neither qdmod nor NumPy (what the guard
    must come before), and leaves the kernel's parent-death signal set to SIGKILL.
    """
    with new_pool(1) as pool:
        pid = pool.submit(os.getpid).result(timeout=300)
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    program = cmdline[cmdline.index(b"-c") + 1].decode()
    assert program.splitlines()[0] == f"path = {str(WORKER_START)!r}", program
    assert program.splitlines()[-1].startswith(f"start['main']({os.getpid()},"), program
    loader = "\n".join(program.splitlines()[:-1])  # all but the call of main
    code = loader + textwrap.dedent("""
        import os, sys
        start['die_with_parent'](os.getppid())
        print(sorted(m for m in sys.modules if m.split('.')[0] in
                     ('qdmod', 'numpy', 'pybullet', 'pandas', 'ribs')))
        import ctypes  # PR_GET_PDEATHSIG (2): the signal sent at the parent's death
        got = ctypes.c_int()
        ctypes.CDLL(None).prctl(2, ctypes.byref(got), 0, 0, 0)
        print(got.value)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["[]", str(int(signal.SIGKILL))]


def test_the_guard_exits_a_worker_whose_parent_died_before_it_ran() -> None:
    """Re-parented before the guard (its parent is not the pid it was given): exit 1."""
    code = textwrap.dedent(f"""
        import os
        start = {{'__name__': 'guard', '__file__': {str(WORKER_START)!r}}}
        with open(start['__file__']) as source:
            exec(compile(source.read(), start['__file__'], 'exec'), start)
        start['die_with_parent'](os.getppid() + 1)
        print("still running")
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert (done.returncode, done.stdout) == (1, "")


#: A middle process that starts a guarded child without ``prctl`` (as on macOS: the
#: watchdog thread alone), prints the child's pid, and waits to be killed.
WATCHED = """
import subprocess, sys, time
child = '''
import os, sys, time
start = {{'__name__': 'guard', '__file__': {path!r}}}
with open(start['__file__']) as source:
    exec(compile(source.read(), start['__file__'], 'exec'), start)
sys.platform = 'darwin'  # no prctl: the portable watchdog alone
start['die_with_parent'](os.getppid())
open({ready!r}, 'w').close()
time.sleep(300)
'''
process = subprocess.Popen([sys.executable, '-c', child])
print(process.pid, flush=True)
time.sleep(300)
"""


def test_without_prctl_the_watchdog_ends_a_worker_within_2_s_of_its_parent(
        tmp_path) -> None:
    ready = tmp_path / "ready"
    middle = subprocess.Popen(
        [sys.executable, "-c", WATCHED.format(path=str(WORKER_START), ready=str(ready))],
        stdout=subprocess.PIPE, text=True, start_new_session=True)
    child: dict[int, str] = {}
    try:
        assert middle.stdout is not None
        pid = int(middle.stdout.readline())
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not ready.exists():
            time.sleep(0.05)
        stat = _stat(pid)
        assert ready.exists() and stat is not None, stat
        child = {pid: stat[2]}
        os.kill(middle.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        middle.wait(timeout=30)
        assert not _gone_within(child, killed_at), "the watchdog did not end the child"
    finally:
        if middle.poll() is None:
            middle.kill()
            middle.wait(timeout=30)
        _kill_all(child)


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
