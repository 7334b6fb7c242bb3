"""The store's writers: its thread, and the writer process for long runs.

Both must store exactly the same rows and checksums; a writer process that dies, or a
batch it cannot write, is a LineageError naming the store, with the batches before it
intact.
"""

from __future__ import annotations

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
from qdmod.lineage.store import PROCESS_AFTER


def batch(index: int, n: int = 30) -> qdmod.Individuals:
    """A batch with failures, crossover, NaN and -0.0 descriptors and odd operators."""
    rng = np.random.default_rng(index)
    ids = np.arange(index * n, (index + 1) * n)
    parents = np.where(rng.random((n, 2)) < 0.5, rng.integers(0, max(1, index * n), (n, 2)), -1)
    status = np.where(rng.random(n) < 0.2, "failed", "ok").astype(object)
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


def test_auto_starts_the_process_after_its_first_batches_and_ends_it_on_close(
        tmp_path: Path) -> None:
    before = writer_children()
    store = write(tmp_path / "auto.sqlite", "auto", batches=PROCESS_AFTER)
    assert writer_children() == before  # a short run never starts it
    write_more = batch(PROCESS_AFTER)
    store.write_batch(write_more, PROCESS_AFTER, 30 * (PROCESS_AFTER + 1),
                      entered=write_more.ids[:1], left=np.array([], dtype=int))
    started = [c for c in writer_children() if c not in before]
    assert len(started) == 1
    assert store.verify() == PROCESS_AFTER + 1
    store.close()
    assert not started[0].is_running() or started[0].status() == psutil.STATUS_ZOMBIE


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


def test_a_writer_process_that_cannot_start_leaves_the_batches_to_the_thread(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    before = writer_children()
    monkeypatch.setattr(sys, "executable", str(tmp_path / "no-such-python"))
    with pytest.warns(RuntimeWarning, match=r"lineage writer process of .*nostart\.sqlite "
                                            r"could not start .*written on a thread"):
        store = write(tmp_path / "nostart.sqlite", "auto", batches=PROCESS_AFTER + 5)
    assert writer_children() == before
    assert store.verify() == PROCESS_AFTER + 5
    store.close()


def test_a_writer_process_that_dies_with_batches_held_is_an_error_at_flush(
        tmp_path: Path) -> None:
    store = LineageStore(tmp_path / "held.sqlite", ["a", "b"], writer="process")
    for b in range(3):  # quickly: held back, not sent yet
        rows = batch(b)
        store.write_batch(rows, b, (b + 1) * 30, entered=rows.ids[:1],
                          left=np.array([], dtype=int))
    (child,) = [c for c in writer_children() if str(tmp_path) in " ".join(c.cmdline())]
    child.send_signal(signal.SIGKILL)
    deadline = time.monotonic() + 30
    while child.status() != psutil.STATUS_ZOMBIE and time.monotonic() < deadline:
        time.sleep(0.01)
    with pytest.raises(LineageError, match=r"writer process of .*held\.sqlite ended"):
        store.flush()
    store.close()
    with LineageStore(tmp_path / "held.sqlite", readonly=True) as again:
        assert again.verify() == again.batches < 3  # whole batches only, none checked bad
