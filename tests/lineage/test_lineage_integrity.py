"""Lineage batch checksums, and resume checking the store against its checkpoint.

Every batch's rows carry a SHA-256 chained to the batch before it; reads check it, so a
changed, removed or reordered row is a LineageError naming the file and the batch.
Resume checks the store's batches against the checkpoint: a deleted, emptied, older or
foreign store, or a changed batch up to the checkpoint, is an error naming the file
(and leaves it as it was); batches after the checkpoint (a crash) are dropped and redone
as before. Stores of older schemas are tested in test_lineage_migration.py.
"""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.cli import main
from qdmod.lineage import LineageError, LineageStore
from qdmod.lineage.batch_rows import BatchRows
from qdmod.lineage.schema import SCHEMA_VERSION

PARAMS = {"init_size": 20, "batch_size": 20}
TOTAL = 200  # ten batches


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


def rows_of(db: sqlite3.Connection, batch: int, evaluation: int) -> BatchRows:
    """Batch ``batch`` rebuilt from the file with plain SQL (Arm: two descriptors)."""
    people = db.execute(
        "SELECT id, parent_0, parent_1, birth, fitness, x, y, status, "
        "operator, error FROM individuals WHERE batch = ? ORDER BY id", (batch,)).fetchall()
    events = db.execute("SELECT id, event FROM events WHERE batch = ?", (batch,)).fetchall()
    column = list(zip(*people, strict=True))
    return BatchRows(
        batch=batch, evaluation=evaluation, ids=np.array(column[0]),
        parents=np.array([[-1 if p is None else p for p in column[i]] for i in (1, 2)]).T,
        births=np.array(column[3]), fitness=np.array(column[4], dtype=float),
        descriptors=np.array(column[5:7], dtype=float).T,
        status=np.array(column[7], dtype=object), operators=np.array(column[8], dtype=object),
        errors=np.array(column[9], dtype=object), genomes=None,
        entered=np.sort([i for i, e in events if e == "survived"]).astype(np.int64),
        left=np.sort([i for i, e in events if e == "removed"]).astype(np.int64))


def test_every_batch_carries_a_checksum_chained_to_the_one_before(stopped: Path) -> None:
    path = stopped / "lineage.sqlite"
    store = LineageStore(path, readonly=True)
    assert store.verify() == store.batches == 5
    assert store.meta["schema_version"] == SCHEMA_VERSION == 4
    db = sqlite3.connect(path)
    heads = db.execute("SELECT batch, evaluation, checksum FROM batches ORDER BY batch")
    previous = None
    for batch, evaluation, checksum in heads.fetchall():
        rebuilt = rows_of(db, batch, evaluation).checksum(previous, None)
        assert checksum == rebuilt == store.batch_checksum(batch)
        previous = checksum
    db.close()
    store.close()


def first_id(path: Path, batch: int) -> int:
    db = sqlite3.connect(path)
    (value,) = db.execute("SELECT first_id FROM batches WHERE batch = ?", (batch,)).fetchone()
    db.close()
    return int(value)


def nudge_a_fitness(path: Path) -> None:
    """Batch 3's first fitness, changed in its last bit."""
    ident = first_id(path, 3)
    db = sqlite3.connect(path)
    (fitness,) = db.execute("SELECT fitness FROM individuals WHERE id = ?", (ident,)).fetchone()
    with db:
        db.execute("UPDATE individuals SET fitness = ? WHERE id = ?",
                   (float(np.nextafter(fitness, np.inf)), ident))
    db.close()


@pytest.mark.parametrize("change, changed, message", [
    (nudge_a_fitness, 3, "batch 3 of lineage store .* does not match its checksum"),
    (lambda p: sql(p, "UPDATE individuals SET operator = 'x' WHERE batch = 3"), 3,
     "batch 3 .* does not match its checksum"),
    (lambda p: sql(p, "UPDATE events SET event = 'removed' WHERE batch = 3"), 3,
     "batch 3 .* does not match its checksum"),
    (lambda p: sql(p, "DELETE FROM events WHERE rowid = (SELECT MAX(rowid) FROM events "
                      "WHERE batch = 3)"), 3, "batch 3 .* does not match its checksum"),
    (lambda p: sql(p, "UPDATE batches SET evaluation = 61 WHERE batch = 3"), 3,
     "batch 3 .* does not match its checksum"),
    (lambda p: sql(p, "UPDATE batches SET checksum = ? WHERE batch = 3", "0" * 64), 3,
     "batch 3 .* does not match its checksum"),
    (lambda p: sql(p, "DELETE FROM batches WHERE batch = 3"), 3,
     r"batch 3 of lineage store .* is missing \(the next is 4\)"),
    (lambda p: sql(p, "UPDATE batches SET batch = 9 WHERE batch = 1"), 1,
     r"batch 1 of lineage store .* is missing"),
])
def test_a_changed_batch_is_an_error_naming_the_file_and_the_batch(stopped, tmp_path, change,
                                                                   changed, message) -> None:
    path = copy_of(stopped, tmp_path / "copy") / "lineage.sqlite"
    ident = first_id(path, changed)
    change(path)
    store = LineageStore(path, readonly=True)
    for read in (store.verify, store.individuals, store.events,
                 lambda: store.individual(ident)):
        with pytest.raises(LineageError, match=message + r".*restore it from a copy, or "
                                                          r"re-run the run"):
            read()


def test_a_changed_meta_entry_is_an_error_naming_the_file(stopped, tmp_path) -> None:
    path = copy_of(stopped, tmp_path / "copy") / "lineage.sqlite"
    sql(path, "UPDATE meta SET value = '[\"a\", \"b\"]' WHERE key = 'descriptor_names'")
    with pytest.raises(LineageError, match=r"the meta table of lineage store .*lineage\.sqlite"
                                           r" does not match its checksum"):
        LineageStore(path, readonly=True)


def test_a_store_changed_while_closed_is_refused_at_every_query(stopped, tmp_path) -> None:
    path = copy_of(stopped, tmp_path / "copy") / "lineage.sqlite"
    store = LineageStore(path, readonly=True)
    assert len(store.individuals()) > 0
    store.close()
    sql(path, "UPDATE meta SET value = '[\"a\", \"b\"]' WHERE key = 'descriptor_names'")
    for _ in range(2):  # the second query must not run on the refused connection
        with pytest.raises(LineageError, match="does not match its checksum"):
            store.individuals()


def test_batches_after_the_checkpoint_are_dropped_and_redone(stopped, whole,
                                                             tmp_path) -> None:
    run_dir = copy_of(stopped, tmp_path / "copy")
    nudge_a_fitness(run_dir / "lineage.sqlite")  # batch 3: before the checkpoint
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
    assert main(["resume", str(run_dir), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lineage.sqlite" in err and "Traceback" not in err, err
    assert files(run_dir) == before  # left as it was
