"""The lineage keeps each evaluation's info (``Evaluations.info``): in its own optional
table, written with its batch by the thread and the writer process, in the batch's
checksum, through resume; stores without info are what they were."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.lineage import LineageError, LineageStore
from qdmod.run.checkpoint_format import CHECKPOINT_NAME

from helpers import InfoSphere, info_of

PARAMS = {"init_size": 40, "batch_size": 20}


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    nan = np.isnan(a)
    return a.shape == b.shape and np.array_equal(nan, np.isnan(b)) \
        and a[~nan].tobytes() == b[~nan].tobytes()


def check_info(store: LineageStore, task: InfoSphere) -> pd.DataFrame:
    """Asserts every individual's stored info is what the task returned for its genome
    (NaN for the ones whose evaluation raised); returns the stored info."""
    assert store.verify() == store.batches
    rows = store.individuals(genomes=True)
    info = store.evaluation_info()
    assert info.index.name == "id" and info.index.tolist() == rows["id"].tolist()
    assert list(info.columns) == ["spread", "samples"]
    genomes = np.stack([task.representation.deserialize(g) for g in rows["genome"]])
    expected = info_of(genomes)
    raised = rows["error"].fillna("").str.startswith("RuntimeError").to_numpy()
    assert raised.any() and (rows["status"] == "unstable").any()  # the test tests them
    for column in expected.values():
        column[raised] = np.nan
    assert same_bits(info["spread"].to_numpy(), expected["spread"])
    assert same_bits(np.stack(info["samples"].to_list()), expected["samples"])
    assert np.isnan(expected["samples"][~raised]).any()  # NaN values, stored as null
    for id_ in (rows["id"][raised].iloc[0], rows["id"][rows["status"] == "unstable"].iloc[0]):
        row = store.individual(int(id_))
        assert set(row["info"]) == {"spread", "samples"}
        assert same_bits(row["info"]["spread"], info.loc[id_, "spread"])
        assert same_bits(row["info"]["samples"], info.loc[id_, "samples"])
    return info


def run(run_dir: Path, **kwargs) -> qdmod.Result:
    with qdmod.Optimizer("map-elites", InfoSphere(dim=4), seed=7, run_dir=run_dir,
                         lineage_genomes=True, strategy_params=PARAMS, **kwargs) as opt:
        return opt.run(300)


def test_the_lineage_holds_each_individuals_info_in_process_and_with_workers(
        tmp_path: Path) -> None:
    task = InfoSphere(dim=4)
    alone = check_info(run(tmp_path / "alone").lineage, task)
    pooled = check_info(run(tmp_path / "pooled", workers=2).lineage, task)
    assert alone.index.tolist() == pooled.index.tolist()
    assert same_bits(alone["spread"].to_numpy(), pooled["spread"].to_numpy())
    assert same_bits(np.stack(alone["samples"].to_list()), np.stack(pooled["samples"].to_list()))
    with sqlite3.connect(tmp_path / "alone" / "lineage.sqlite") as db:
        one = db.execute("SELECT id, json_extract(info, '$.spread'), "
                         "json_extract(info, '$.samples[0]') FROM evaluation_info "
                         "ORDER BY id LIMIT 1").fetchone()
    assert one[1] == alone.loc[one[0], "spread"] and one[2] == alone.loc[one[0], "samples"][0]


def test_a_resumed_run_truncates_and_goes_on_writing_info(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    with qdmod.Optimizer("map-elites", InfoSphere(dim=4), seed=7, run_dir=run_dir,
                         lineage_genomes=True, strategy_params=PARAMS,
                         checkpoint_every=3) as opt:
        opt.run(120)  # 5 batches, checkpointed at the end of run()
        shutil.copy(run_dir / CHECKPOINT_NAME, tmp_path / "kept.npz")
        opt.run(200)
        written = opt.lineage_store.batches
    # As if the run had died after 5 batches' checkpoint: the store holds batches after it.
    shutil.copy(tmp_path / "kept.npz", run_dir / CHECKPOINT_NAME)
    with qdmod.Optimizer.resume(run_dir, trust_checkpoint=True) as resumed:
        assert resumed.lineage_store is not None
        assert resumed.lineage_store.batches < written  # those after the checkpoint dropped
        result = resumed.run(400)
        info = check_info(result.lineage, InfoSphere(dim=4))
    whole = run(tmp_path / "whole")  # the uninterrupted run, to 300: the same rows so far
    first = whole.lineage.evaluation_info()
    assert same_bits(info.loc[first.index, "spread"].to_numpy(), first["spread"].to_numpy())


def test_ask_and_tell_take_info(tmp_path: Path) -> None:
    task = qdmod.tasks.Sphere(dim=3)
    with qdmod.Optimizer("map-elites", task, seed=2, lineage=tmp_path / "l.sqlite",
                         strategy_params=PARAMS) as opt:
        batch = opt.ask()
        out = task.evaluate(batch.genomes)
        with pytest.raises(ValueError, match="info column 'spread' of shape"):
            opt.tell(out.fitness, out.descriptors, info={"spread": np.ones(3)})
        spread = np.linspace(0, 1, len(batch))
        opt.tell(out.fitness, out.descriptors, info={"spread": spread})
        batch = opt.ask()
        out = task.evaluate(batch.genomes)
        opt.tell(out.fitness, out.descriptors)  # a batch without info
        store = opt.lineage_store
        assert store is not None
        info = store.evaluation_info()
        assert info.index.tolist() == list(range(40)) and same_bits(info["spread"], spread)
        assert "info" not in store.individual(45).index
        assert store.individual(3)["info"] == {"spread": spread[3]}
        assert store.verify() == 2


def batch(index: int, n: int = 6, info: bool = True) -> qdmod.Individuals:
    rng = np.random.default_rng(index)
    status = np.array(["ok", "failed"] * (n // 2), dtype=object)
    columns = {"x": rng.normal(size=n), "xs": rng.normal(size=(n, 2))}
    columns["x"][1] = np.nan
    columns["xs"][0] = [-0.0, np.inf]
    return qdmod.Individuals(
        genomes=np.zeros((n, 1)), parents=np.full((n, 2), -1), operators=np.full(n, "init",
                                                                                 object),
        ids=np.arange(index * n, (index + 1) * n)[::-1], births=np.zeros(n, int),
        fitness=np.where(status == "ok", 1.0, np.nan), descriptors=rng.normal(size=(n, 2)),
        status=status, errors=np.where(status == "ok", None, "boom").astype(object),
        info={name: column[::-1] for name, column in columns.items()} if info else None)


def write(store: LineageStore, index: int, info: bool = True) -> qdmod.Individuals:
    rows = batch(index, info=info)
    store.write_batch(rows, index, (index + 1) * 6, entered=rows.ids[:2],
                      left=np.array([], dtype=int))
    return rows


def tables(path: Path) -> set[str]:
    with sqlite3.connect(path) as db:
        return {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}


@pytest.mark.parametrize("writer", ["thread", "process"])
def test_a_store_without_the_table_takes_info_and_checks_it(tmp_path: Path, writer) -> None:
    path, plain = tmp_path / "info.sqlite", tmp_path / "plain.sqlite"
    with LineageStore(path, ["a", "b"], writer=writer) as store, \
            LineageStore(plain, ["a", "b"], writer=writer) as without:
        write(store, 0, info=False)
        write(without, 0, info=False)
        write(without, 1, info=False)
    assert "evaluation_info" not in tables(path)
    with LineageStore(plain, readonly=True) as without:
        assert without.evaluation_info().empty and without.verify() == 2
        plain_checksums = [without.batch_checksum(b) for b in range(2)]
    with LineageStore(path, writer=writer) as store:  # opened again, as resume does
        rows = write(store, 1)
        assert store.verify() == 2
        assert store.batch_checksum(0) == plain_checksums[0]
        assert store.batch_checksum(1) != plain_checksums[1]  # its info is in it
        info = store.evaluation_info()
        assert info.index.tolist() == list(range(6, 12))
        assert rows.info is not None
        order = np.argsort(rows.ids)
        assert same_bits(info["x"].to_numpy(), rows.info["x"][order])
        assert same_bits(np.stack(info["xs"].to_list()), rows.info["xs"][order])
        assert str(np.stack(info["xs"].to_list())[0, 0]) == "-0.0"  # bit for bit
        assert "info" not in store.individual(0).index
        assert store.individual(11)["info"]["xs"] == rows.info["xs"][0].tolist()
        assert np.isnan(store.individual(7)["info"]["x"])
        assert store.individual(6)["info"]["xs"][1] == np.inf
        write(store, 2)
        assert store.truncate(2) == 1
        assert store.evaluation_info().index.max() == 11
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT COUNT(*) FROM evaluation_info").fetchone()[0] == 6
        db.execute("UPDATE evaluation_info SET info = replace(info, '\"x\":', '\"y\":') "
                   "WHERE id = 7")
    with LineageStore(path, readonly=True) as store, \
            pytest.raises(LineageError, match=r"batch 1 of lineage store .* does not match"):
        store.verify()
    with sqlite3.connect(path) as db:
        db.execute("DROP TABLE evaluation_info")
    with LineageStore(path, readonly=True) as store, \
            pytest.raises(LineageError, match=r"batch 1 of lineage store .* does not match"):
        store.verify()
