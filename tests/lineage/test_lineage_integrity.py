"""Lineage batch checksums, and resume checking the store against its checkpoint.

Every batch row carries a SHA-256 chained to the batch before it; every read checks it,
so a changed, removed or reordered batch is a LineageError naming the file and the
batch. Resume checks the store's batches against the checkpoint: a deleted, emptied,
older or foreign store, or a changed batch up to the checkpoint, is an error naming the
file (and leaves it as it was); batches after the checkpoint (a crash) are dropped and
redone as before. Stores written before checksums stay readable and resumable.
"""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pandas as pd
import pytest

import qdmod
from qdmod.cli import main
from qdmod.lineage import LineageError, LineageStore
from qdmod.lineage.store import META_CHECKSUM, row_checksum

PARAMS = {"init_size": 20, "batch_size": 20}
TOTAL = 200  # ten batches
COLUMNS = ("batch, evaluation, size, ids, parents, births, fitness, descriptors, status, "
           "operators, errors, genomes, entered, left")


def task() -> qdmod.Task:
    return qdmod.tasks.Arm(dof=4)


@pytest.fixture(scope="module")
def stopped(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A GA run stopped after batch 5, checkpointed after batch 4 (the store holds 5)."""
    run_dir = tmp_path_factory.mktemp("stopped") / "run"
    with qdmod.Optimizer("ga", task(), seed=4, run_dir=run_dir, checkpoint_every=2,
                         strategy_params=PARAMS) as opt:
        opt.budget = TOTAL
        for _ in range(5):
            opt.step()
    return run_dir


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> qdmod.Result:
    """The same run, never stopped."""
    run_dir = tmp_path_factory.mktemp("whole") / "run"
    opt = qdmod.Optimizer("ga", task(), seed=4, run_dir=run_dir, strategy_params=PARAMS)
    return opt.run(TOTAL)


def copy_of(run_dir: Path, target: Path) -> Path:
    return shutil.copytree(run_dir, target)


def sql(path: Path, statement: str, *params) -> None:
    db = sqlite3.connect(path)
    with db:
        db.execute(statement, params)
    db.close()


def files(folder: Path) -> dict[str, bytes]:
    """The folder's files by name (SQLite's -wal and -shm of open connections aside)."""
    return {p.name: p.read_bytes() for p in folder.iterdir()
            if p.is_file() and not p.name.endswith(("-wal", "-shm"))}


def assert_same(a: qdmod.Result, b: qdmod.Result) -> None:
    pd.testing.assert_frame_equal(a.metrics.drop(columns="elapsed_s"),
                                  b.metrics.drop(columns="elapsed_s"))
    pd.testing.assert_frame_equal(a.lineage.individuals(), b.lineage.individuals())
    pd.testing.assert_frame_equal(a.lineage.events(), b.lineage.events())


def test_every_batch_carries_a_checksum_chained_to_the_one_before(stopped: Path) -> None:
    path = stopped / "lineage.sqlite"
    store = LineageStore(path, readonly=True)
    assert store.verify() == store.batches == 5
    assert store.meta["schema_version"] == 2
    db = sqlite3.connect(path)
    rows = db.execute(f"SELECT {COLUMNS}, checksum FROM batches ORDER BY batch").fetchall()
    db.close()
    previous = None
    for row in rows:
        assert row[-1] == row_checksum(previous, row[:-1]) == store.batch_checksum(row[0])
        previous = row[-1]
    store.close()


def flip_a_fitness_byte(path: Path) -> None:
    db = sqlite3.connect(path)
    (blob,) = db.execute("SELECT fitness FROM batches WHERE batch = 3").fetchone()
    changed = bytearray(blob)
    changed[5] ^= 0x10
    with db:
        db.execute("UPDATE batches SET fitness = ? WHERE batch = 3", (bytes(changed),))
    db.close()


@pytest.mark.parametrize("change, message", [
    (flip_a_fitness_byte, "batch 3 of lineage store .* does not match its checksum"),
    (lambda p: sql(p, "UPDATE batches SET evaluation = 61 WHERE batch = 3"),
     "batch 3 .* does not match its checksum"),
    (lambda p: sql(p, "UPDATE batches SET checksum = ? WHERE batch = 3", "0" * 64),
     "batch 3 .* does not match its checksum"),
    (lambda p: sql(p, "DELETE FROM batches WHERE batch = 3"),
     r"batch 3 of lineage store .* is missing \(the next is 4\)"),
    (lambda p: sql(p, "UPDATE batches SET batch = 9 WHERE batch = 1"),
     r"batch 1 of lineage store .* is missing"),
])
def test_a_changed_batch_is_an_error_naming_the_file_and_the_batch(stopped, tmp_path, change,
                                                                   message) -> None:
    path = copy_of(stopped, tmp_path / "copy") / "lineage.sqlite"
    change(path)
    store = LineageStore(path, readonly=True)
    for read in (store.verify, store.individuals, store.events, lambda: store.individual(0)):
        with pytest.raises(LineageError, match=message + r".*restore it from a copy, or "
                                                          r"re-run the run"):
            read()


def test_a_changed_meta_entry_is_an_error_naming_the_file(stopped, tmp_path) -> None:
    path = copy_of(stopped, tmp_path / "copy") / "lineage.sqlite"
    sql(path, "UPDATE meta SET value = '[\"a\", \"b\"]' WHERE key = 'descriptor_names'")
    with pytest.raises(LineageError, match=r"the meta table of lineage store .*lineage\.sqlite"
                                           r" does not match its checksum"):
        LineageStore(path, readonly=True)


def to_schema_1(path: Path) -> None:
    """The store as qdmod 0.1 wrote it: no checksum column, no meta checksum."""
    db = sqlite3.connect(path)
    with db:
        db.execute("ALTER TABLE batches DROP COLUMN checksum")
        db.execute("DELETE FROM meta WHERE key = ?", (META_CHECKSUM,))
        db.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    db.close()


def test_a_store_written_before_checksums_is_read_and_resumed(stopped, whole,
                                                              tmp_path) -> None:
    run_dir = copy_of(stopped, tmp_path / "copy")
    to_schema_1(run_dir / "lineage.sqlite")
    old = LineageStore(run_dir / "lineage.sqlite", readonly=True)
    assert old.batches == 5 and old.batch_checksum(0) is None
    assert len(old.individuals()) == 100
    old.close()
    with qdmod.Optimizer.resume(run_dir) as opt:
        resumed = opt.run(TOTAL)
        assert_same(resumed, whole)
    store = LineageStore(run_dir / "lineage.sqlite", readonly=True)
    assert store.meta["schema_version"] == 2
    assert [store.batch_checksum(b) is None for b in range(10)] == [True] * 4 + [False] * 6
    assert store.verify() == 10


def test_batches_after_the_checkpoint_are_dropped_and_redone(stopped, whole,
                                                             tmp_path) -> None:
    run_dir = copy_of(stopped, tmp_path / "copy")
    flip_a_fitness_byte(run_dir / "lineage.sqlite")  # batch 3: before the checkpoint
    sql(run_dir / "lineage.sqlite", "UPDATE batches SET evaluation = 0 WHERE batch = 4")
    with pytest.raises(LineageError, match="batch 3 of lineage store"):
        qdmod.Optimizer.resume(run_dir)
    run_dir = copy_of(stopped, tmp_path / "again")
    sql(run_dir / "lineage.sqlite", "UPDATE batches SET evaluation = 0 WHERE batch = 4")
    with qdmod.Optimizer.resume(run_dir) as opt:  # batch 4 is after the checkpoint: redone
        assert opt.evaluations == 80
        assert_same(opt.run(TOTAL), whole)


def other_run_store(target: Path, seed: int, batches: int) -> None:
    """``target``: the lineage store of another GA run of ``batches`` batches."""
    folder = target.parent.parent / f"other-{seed}-{batches}"
    with qdmod.Optimizer("ga", task(), seed=seed, run_dir=folder,
                         strategy_params=PARAMS) as opt:
        opt.run(20 * batches)
    shutil.copyfile(folder / "lineage.sqlite", target)


@pytest.mark.parametrize("replace, message", [
    (lambda p: p.unlink(),
     r"lineage store .*lineage\.sqlite is missing, but the checkpoint counts 4 batches in "
     r"it: it was deleted or replaced after the run wrote it"),
    (lambda p: p.write_bytes(b""),
     r"lineage store .*lineage\.sqlite is empty, but the checkpoint counts 4 batches"),
    (lambda p: other_run_store(p, seed=4, batches=3),  # the same run, copied too early
     r"lineage store .*lineage\.sqlite holds 3 batches, but the checkpoint counts 4: it was "
     r"deleted, replaced or truncated"),
    (lambda p: other_run_store(p, seed=5, batches=6),
     r"lineage store .*lineage\.sqlite is not the one the checkpoint was written with \(its "
     r"batch 3 differs\): it was replaced"),
])
def test_resume_refuses_a_store_that_is_not_the_checkpoints(stopped, tmp_path, replace,
                                                            message, capsys) -> None:
    run_dir = copy_of(stopped, tmp_path / "copy")
    replace(run_dir / "lineage.sqlite")
    before = files(run_dir)
    with pytest.raises(LineageError, match=message):
        qdmod.Optimizer.resume(run_dir)
    capsys.readouterr()
    assert main(["resume", str(run_dir), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lineage.sqlite" in err and "Traceback" not in err, err
    assert files(run_dir) == before  # left as it was
