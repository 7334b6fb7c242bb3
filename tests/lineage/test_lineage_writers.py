"""The store's writers: its thread, and the writer process for long runs.

Both must store exactly the same rows and checksums; a writer process that dies, or a
batch it cannot write, is a LineageError naming the store, with the batches before it
intact.
"""

from __future__ import annotations

import pickle
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest

import qdmod
from qdmod.lineage import LineageError, LineageStore
from qdmod.lineage import store as store_module
from qdmod.lineage.store import FAST_BATCHES
from qdmod.lineage.writer_process import ProcessWriter


def batch(index: int, n: int = 30) -> qdmod.Individuals:
    """A batch with failures (but every third), crossover, NaN and -0.0 descriptors and
    odd operators."""
    rng = np.random.default_rng(index)
    ids = np.arange(index * n, (index + 1) * n)
    parents = np.where(rng.random((n, 2)) < 0.5, rng.integers(0, max(1, index * n), (n, 2)), -1)
    status = np.where(rng.random(n) < (0.2 if index % 3 else 0), "failed", "ok").astype(object)
    fitness = np.where(status == "ok", rng.normal(size=n), np.nan)
    descriptors = rng.normal(size=(n, 2))
    descriptors[0] = [-0.0, np.nan]
    return qdmod.Individuals(
        genomes=np.zeros((n, 1)), parents=parents,
        operators=rng.choice(["mutation", "crossover", "it's"], n).astype(object), ids=ids,
        births=np.full(n, index * n), fitness=fitness, descriptors=descriptors,
        status=status, errors=np.where(status == "failed", "boom", None).astype(object))


def write(path: Path, writer: str, batches: int = 25) -> LineageStore:
    store = LineageStore(path, ["a", "b"], writer=writer)
    for b in range(batches):
        rows = batch(b)
        store.write_batch(rows, b, (b + 1) * 30, entered=rows.ids[:5], left=rows.ids[:5] - 30
                          if b else np.array([], dtype=int), genomes=[f"g{i}" for i in rows.ids])
    store.flush()
    return store


def test_the_writer_process_stores_what_the_thread_stores(tmp_path: Path) -> None:
    by_thread = write(tmp_path / "thread.sqlite", "thread")
    by_process = write(tmp_path / "process.sqlite", "process")
    for store in (by_thread, by_process):
        assert store.verify() == 25
    rows = by_process.individuals()
    every_third = rows["batch"] % 3 == 0  # batches where every evaluation succeeded
    assert (rows.loc[every_third, "status"] == "ok").all()
    assert rows.loc[every_third, "error"].isna().all()
    assert (rows.loc[~every_third, "status"] == "failed").any()
    assert (rows.loc[rows["status"] == "failed", "error"] == "boom").all()
    pd.testing.assert_frame_equal(by_thread.individuals(genomes=True),
                                  by_process.individuals(genomes=True))
    pd.testing.assert_frame_equal(by_thread.events(), by_process.events())
    assert [by_thread.batch_checksum(b) for b in range(25)] == [
        by_process.batch_checksum(b) for b in range(25)]
    by_thread.close()
    by_process.close()
    assert not list(tmp_path.glob("*-wal")) and not list(tmp_path.glob("*-shm"))


def writer_children() -> list[psutil.Process]:
    return [c for c in psutil.Process().children() if "_write_batches.py" in " ".join(
        c.cmdline())]


def test_auto_keeps_slow_batches_on_its_thread(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(store_module, "FAST_BATCH_SECONDS", 0.01)
    before = writer_children()
    store = LineageStore(tmp_path / "slow.sqlite", ["a", "b"])  # "auto", the default
    for b in range(3 * FAST_BATCHES):
        time.sleep(0.015)
        rows = batch(b)
        store.write_batch(rows, b, (b + 1) * 30, entered=rows.ids[:1],
                          left=np.array([], dtype=int))
    assert writer_children() == before  # a costly task's run never starts it
    assert store.verify() == 3 * FAST_BATCHES
    store.close()


def test_auto_moves_fast_batches_to_the_process_and_ends_it_on_close(tmp_path: Path) -> None:
    before = writer_children()
    store = LineageStore(tmp_path / "fast.sqlite", ["a", "b"])
    for b in range(FAST_BATCHES + 10):
        rows = batch(b)
        store.write_batch(rows, b, (b + 1) * 30, entered=rows.ids[:1],
                          left=np.array([], dtype=int))
        assert isinstance(store._writers.writer, ProcessWriter) == (b >= FAST_BATCHES)
    started = [c for c in writer_children() if c not in before]
    assert len(started) == 1
    assert store.verify() == FAST_BATCHES + 10  # thread and process batches chain as one
    store.close()
    assert not started[0].is_running() or started[0].status() == psutil.STATUS_ZOMBIE
    assert not list(tmp_path.glob("*-wal"))


def test_a_writer_process_that_dies_is_an_error_naming_the_store(tmp_path: Path) -> None:
    store = write(tmp_path / "killed.sqlite", "process", batches=3)
    (child,) = [c for c in writer_children() if str(tmp_path) in " ".join(c.cmdline())]
    child.send_signal(signal.SIGKILL)
    deadline = time.monotonic() + 30  # dead, not reaped: the store reads its exit code
    while child.status() != psutil.STATUS_ZOMBIE and time.monotonic() < deadline:
        time.sleep(0.01)
    rows = batch(3)
    with pytest.raises(LineageError, match=r"the lineage writer process of .*killed\.sqlite "
                                           r"ended \(exit code -9\)"):
        store.write_batch(rows, 3, 120, entered=rows.ids[:1], left=np.array([], dtype=int))
        store.flush()
    store.close()  # raised once already: not again
    with LineageStore(tmp_path / "killed.sqlite", readonly=True) as again:
        assert again.verify() == 3  # the batches before are intact


def test_a_full_disk_in_the_writer_process_is_the_same_error_as_on_the_thread(
        tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import resource, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        import numpy as np
        from qdmod.lineage import LineageError
        from test_lineage_writers import batch, write
        for kind in ("thread", "process"):
            # set before the store (and so its writer process) starts: children inherit it
            resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, resource.RLIM_INFINITY))
            store = write(__import__("pathlib").Path({str(tmp_path)!r}) / f"{{kind}}.sqlite",
                          kind, batches=2)
            try:
                for b in range(2, 400):
                    rows = batch(b, n=300)
                    store.write_batch(rows, b, (b + 1) * 300, entered=rows.ids[:1],
                                      left=np.array([], dtype=int),
                                      genomes=["x" * 500 + str(i) for i in rows.ids])
                store.flush()
            except LineageError as error:
                print(kind, error)
            resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY,) * 2)
            store.close()
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, cwd=Path(__file__).parents[2])
    lines = done.stdout.splitlines()
    assert len(lines) == 2, (done.stdout, done.stderr)
    for line, kind in zip(lines, ("thread", "process"), strict=True):
        assert line.startswith(f"{kind} could not write batch ") and \
            f"lineage store {tmp_path / (kind + '.sqlite')}: " in line, line
        assert line.endswith("(is the disk full or the directory read-only?); the batches "
                             "before it are intact"), line
    for kind in ("thread", "process"):
        with LineageStore(tmp_path / f"{kind}.sqlite", readonly=True) as store:
            assert store.verify() >= 2


@pytest.mark.parametrize("python, says", [("no-such-python", "could not start"),
                                          ("/bin/false", "ended as it started")])
def test_a_writer_process_that_cannot_start_leaves_the_batches_to_the_thread(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, python: str, says: str) -> None:
    before = writer_children()
    monkeypatch.setattr(sys, "executable", str(tmp_path / python))
    with pytest.warns(RuntimeWarning, match=rf"lineage writer process of .*nostart\.sqlite "
                                            rf"{says}.*written on a thread"):
        store = write(tmp_path / "nostart.sqlite", "auto", batches=FAST_BATCHES + 5)
    assert writer_children() == before
    assert store.verify() == FAST_BATCHES + 5  # none lost, those sent to it included
    store.close()


def test_the_writer_process_imports_neither_qdmod_nor_its_heavy_dependencies() -> None:
    child = Path(qdmod.lineage.__file__).with_name("_write_batches.py")
    script = textwrap.dedent(f"""
        import runpy, sys
        namespace = runpy.run_path({str(child)!r})  # as the child runs it, but main()
        batch_rows = namespace["_batch_rows_module"]()
        print(batch_rows.write_columns.__module__)
        print(sorted(m for m in ("qdmod.individuals", "qdmod.optimizer", "ribs", "pandas",
                                 "pybullet") if m in sys.modules))
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, cwd="/")
    assert done.stdout.splitlines() == ["qdmod.lineage.batch_rows", "[]"], done.stderr


def test_a_missing_parent_is_the_same_id_for_the_writer_as_for_qdmod() -> None:
    from qdmod.lineage import _write_batches

    assert _write_batches.NO_PARENT == qdmod.individuals.NO_PARENT


@pytest.mark.parametrize("batches", [1, 40])  # killed while it starts / while it writes
def test_a_writer_process_writes_nothing_once_its_parent_is_killed(
        tmp_path: Path, batches: int) -> None:
    path = tmp_path / "orphan.sqlite"
    script = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        import numpy as np
        from qdmod.lineage import LineageStore
        from test_lineage_writers import batch
        store = LineageStore({str(path)!r}, ["a", "b"], writer="process")
        for b in range({batches}):  # slower to write than to make: the pipe fills up
            rows = batch(b, n=2000)
            store.write_batch(rows, b, 2000 * (b + 1), entered=rows.ids[:1],
                              left=np.array([], dtype=int),
                              genomes=[str(i) * (1 + 400 // len(str(i))) for i in rows.ids])
            if b == 0 and {batches} > 1:
                store.flush()  # it has started: the next batches go down the pipe
        print(store._writers.writer._ready, store._writers.writer._process.pid, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).parents[2])
    assert done.returncode == -signal.SIGKILL, done.stderr
    ready, pid = done.stdout.split()
    assert ready == str(batches > 1)  # still starting / writing when the parent died
    as_killed = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    deadline = time.monotonic() + 30
    while psutil.pid_exists(int(pid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not psutil.pid_exists(int(pid))  # the writer ended with its parent ...
    time.sleep(0.2)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == as_killed  # ... at once
    with LineageStore(path, readonly=True) as store:
        assert store.verify() == store.batches < batches  # whole batches, and not all


def test_what_the_process_is_sent_is_the_batch_again_once_unpacked() -> None:
    from qdmod.lineage._write_batches import packed, unpacked
    from qdmod.lineage.batch_rows import batch_columns

    rows = batch(4)  # failures: status and errors are sent; descriptors hold NaN and -0.0
    odd = rows.with_(operators=np.array([["a"]] * 15 + [["b"]] * 15, dtype=object)[:, 0])
    for each in (rows, odd):
        columns = batch_columns(each, 4, 150, rows.ids[:2], rows.ids[:1] - 30, "archive")
        again = unpacked(pickle.loads(pickle.dumps(packed(columns))))
        assert again.keys() == columns.keys()
        for name, value in columns.items():
            if isinstance(value, np.ndarray):
                assert value.dtype == again[name].dtype and value.shape == again[name].shape
                assert np.array_equal(value, again[name], equal_nan=value.dtype != object)
                if value.dtype.kind == "f":  # -0.0 stays -0.0: the writer normalises it
                    assert np.array_equal(np.signbit(value), np.signbit(again[name]))
            else:
                assert value == again[name]
    ok = batch(0).with_(operators=np.full(30, "mutation", dtype=object))  # no failures
    sent = packed(batch_columns(ok, 0, 30, ok.ids[:0], ok.ids[:0], "archive"))
    assert sent["status"] is None and sent["errors"] is None
    assert sent["operators"] == ("filled", "mutation", 30)
    assert unpacked(sent)["operators"].tolist() == ["mutation"] * 30
