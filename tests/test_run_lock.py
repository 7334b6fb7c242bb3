"""One writer per run folder: a run or resume holds ``run.lock``; a second writer, in
another process or this one, gets a RunLockedError naming the holder; a SIGKILLed
holder's lock is free again; ``qdmod run --out`` refuses a non-empty folder unless
``--overwrite``. Tested with real concurrent processes."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import qdmod
from qdmod.lineage import LineageStore
from qdmod.run.lock import LOCK_NAME, RunLock, RunLockedError, check_unlocked

RUN = ["run", "--task", "arm", "--dim", "6", "--evaluations", "3000", "--batch-size", "20",
       "--init-size", "20", "--seed", "2", "--checkpoint-every", "2", "--no-progress"]


def qdmod_command(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "qdmod.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


#: The files of a run that do not depend on wall-clock time.
DETERMINISTIC = ("archive.csv", "config.json", "population.csv", "population_genomes.npy")


def assert_same_run(folder: Path, reference: Path) -> None:
    """``folder`` holds the run of ``reference``: same files, same results."""
    mine, alone = files(folder), files(reference)
    # A SIGKILL mid-checkpoint leaves a temporary file (issue 15 item 7, not this one's).
    mine = {name: data for name, data in mine.items() if not name.startswith(".checkpoint-")}
    assert mine.keys() == alone.keys()
    for name in DETERMINISTIC:
        assert mine[name] == alone[name], name


def start_holder(out: Path) -> subprocess.Popen:
    """``qdmod run RUN --out out`` in a new process, returned once it holds the folder
    (its lock file names it) and has written its first checkpoint."""
    proc = subprocess.Popen([sys.executable, "-m", "qdmod.cli", *RUN, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        try:
            holder = json.loads((out / LOCK_NAME).read_text())
            if holder["pid"] == proc.pid and (out / "checkpoint.npz").is_file():
                return proc
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"the holder did not start: {proc.communicate()}")


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted run of RUN, alone."""
    root = tmp_path_factory.mktemp("reference")
    done = qdmod_command([*RUN, "--out", "ref"], cwd=root)
    assert done.returncode == 0, done.stderr
    return root / "ref"


def test_a_second_run_and_a_resume_fail_while_the_first_runs(tmp_path, reference) -> None:
    out = tmp_path / "r"
    proc = start_holder(out)
    try:
        os.kill(proc.pid, signal.SIGSTOP)  # keep it mid-run (and holding the lock)
        holder = f"pid {proc.pid}"
        for args in ([*RUN, "--out", str(out)], [*RUN, "--out", str(out), "--overwrite"],
                     ["resume", str(out), "--no-progress"]):
            contender = qdmod_command(args, cwd=tmp_path)
            assert contender.returncode == 1, (args, contender.stderr)
            err = contender.stderr
            assert err.startswith("qdmod: error: ") and err.count("\n") == 1, err
            assert holder in err and str(out) in err and "in use by" in err, err
            assert socket.gethostname() in err and "since" in err, err
            assert proc.poll() is None, "the holder ended while stopped"
        assert (out / "checkpoint.npz").is_file()  # --overwrite emptied nothing
    finally:
        os.kill(proc.pid, signal.SIGCONT)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    assert "3000 evaluations" in stdout
    assert not (out / LOCK_NAME).exists()  # released, and the file removed
    assert_same_run(out, reference)  # intact: as the run alone
    with LineageStore(out / "lineage.sqlite", readonly=True) as store:
        assert len(store) == 3000


def test_a_sigkilled_holder_leaves_a_lock_that_resume_takes_over(tmp_path, reference) -> None:
    out = tmp_path / "r"
    proc = start_holder(out)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert json.loads((out / LOCK_NAME).read_text())["pid"] == proc.pid  # left behind
    check_unlocked(out)  # ...but free: the kernel released it with the process

    resumed = qdmod_command(["resume", str(out), "--no-progress"], cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    warning = [line for line in resumed.stderr.splitlines() if "stale lock" in line]
    assert len(warning) == 1 and f"pid {proc.pid}" in warning[0], resumed.stderr
    assert warning[0].startswith("qdmod: warning: ") and "no longer running" in warning[0]
    assert not (out / LOCK_NAME).exists()
    assert_same_run(out, reference)


def test_out_naming_a_non_empty_folder_needs_overwrite(tmp_path, reference) -> None:
    out = tmp_path / "r"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    (out / "old").mkdir()
    (out / "old" / "x.csv").write_text("1,2\n")
    before = files(out)
    refused = qdmod_command([*RUN, "--out", str(out)], cwd=tmp_path)
    assert refused.returncode == 1
    assert refused.stderr.startswith(f"qdmod run: error: --out {out} is not empty")
    assert "--overwrite" in refused.stderr and refused.stderr.count("\n") == 1
    assert files(out) == before  # byte for byte
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "old"]

    done = qdmod_command([*RUN, "--out", str(out), "--overwrite"], cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert_same_run(out, reference)  # emptied first: a run folder like any other
    finished = files(out)

    again = qdmod_command([*RUN, "--out", str(out)], cwd=tmp_path)  # a finished run
    assert again.returncode == 1 and "is not empty" in again.stderr
    assert files(out) == finished


def small_optimizer(run_dir: Path) -> qdmod.Optimizer:
    return qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                           run_dir=run_dir, checkpoint_every=1,
                           strategy_params={"init_size": 4, "batch_size": 4, "elitism": 1})


def test_two_optimizers_on_one_run_dir_in_one_process(tmp_path) -> None:
    run_dir = tmp_path / "run"
    first = small_optimizer(run_dir)
    assert json.loads((run_dir / LOCK_NAME).read_text())["pid"] == os.getpid()
    with pytest.raises(RunLockedError, match=rf"pid {os.getpid()} \(this process\)") as info:
        small_optimizer(run_dir)
    assert isinstance(info.value, qdmod.QdmodError) and isinstance(info.value, RuntimeError)
    assert info.value.holder["pid"] == os.getpid()
    first.run(8)
    with pytest.raises(RunLockedError):
        qdmod.Optimizer.resume(run_dir)
    first.close()
    assert not (run_dir / LOCK_NAME).exists()
    first.close()  # twice: nothing more happens
    with qdmod.Optimizer.resume(run_dir) as resumed:
        with pytest.raises(RunLockedError):
            small_optimizer(run_dir)
        resumed.run(16)
    with small_optimizer(tmp_path / "other"), small_optimizer(tmp_path / "third"):
        pass  # different folders do not conflict
    small_optimizer(run_dir).close()


def test_an_optimizer_that_never_ran_leaves_no_folder(tmp_path) -> None:
    small_optimizer(tmp_path / "a" / "b").close()
    assert not (tmp_path / "a" / "b").exists()


def test_the_lock_is_released_when_the_process_ends_without_close(tmp_path) -> None:
    run_dir = tmp_path / "run"
    script = textwrap.dedent(f"""
        import qdmod
        opt = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                              run_dir={str(run_dir)!r}, checkpoint_every=1,
                              strategy_params={{"init_size": 4, "batch_size": 4,
                                               "elitism": 1}})
        opt.run(8)
        keep = opt  # never closed
    """)
    subprocess.run([sys.executable, "-c", script], check=True, timeout=300)
    assert (run_dir / "checkpoint.npz").is_file() and not (run_dir / LOCK_NAME).exists()
    qdmod.Optimizer.resume(run_dir).close()


def test_a_lock_left_on_another_host_is_not_taken_over(tmp_path) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    record = {"pid": 1234, "host": "not-" + socket.gethostname(),
              "started": "2025-01-01T00:00:00+00:00", "command": "qdmod run"}
    (run_dir / LOCK_NAME).write_text(json.dumps(record))
    with pytest.raises(RunLockedError, match=r"pid 1234 on host not-.*another host.*remove"):
        RunLock.acquire(run_dir)
    assert json.loads((run_dir / LOCK_NAME).read_text()) == record  # left alone


def test_a_stale_lock_of_this_host_is_taken_over_with_a_warning(tmp_path) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (run_dir / LOCK_NAME).write_text(json.dumps({"pid": dead.pid,
                                                 "host": socket.gethostname()}))
    with pytest.warns(RuntimeWarning, match=rf"stale lock of pid {dead.pid}\b"):
        lock = RunLock.acquire(run_dir)
    assert lock.held and json.loads(lock.path.read_text())["pid"] == os.getpid()
    lock.release()
    assert not lock.held and not lock.path.exists()
    with pytest.raises(FileNotFoundError):
        RunLock.acquire(tmp_path / "missing", create=False)
