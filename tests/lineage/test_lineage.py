"""The lineage store: recording, queries, rebuilt populations, crash safety."""

from __future__ import annotations

import signal
import textwrap

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.lineage import LineageError, LineageStore

from helpers import FlakySphere, kill_when_ready


class PopulationSnapshots(qdmod.Callback):
    """The strategy's population ids after every batch, keyed by evaluation count."""

    def __init__(self) -> None:
        self.ids: dict[int, set[int]] = {}

    def on_batch(self, optimizer, batch, metrics) -> None:
        self.ids[metrics["evaluations"]] = set(optimizer.strategy.population().ids.tolist())


@pytest.mark.parametrize("strategy", ["map-elites", "nsga2", "ga"])
def test_population_rebuilt_at_k_is_the_strategys_population_then(strategy, tmp_path) -> None:
    snapshots = PopulationSnapshots()
    params = {"init_size": 60, "batch_size": 60}
    with qdmod.Optimizer(strategy, qdmod.tasks.Arm(dof=5), seed=2, run_dir=tmp_path,
                         callbacks=[snapshots], strategy_params=params) as opt:
        opt.run(1200)
    store = LineageStore(tmp_path / "lineage.sqlite", readonly=True)
    assert len(store) == 1200
    assert store.meta["strategy"] == strategy
    for k, ids in snapshots.ids.items():
        assert set(store.population_at(k)["id"]) == ids, k
    assert set(store.final_population()["id"]) == snapshots.ids[1200]


def test_every_individual_is_recorded_with_parents_status_and_error(tmp_path) -> None:
    path = tmp_path / "flaky.sqlite"
    with qdmod.Optimizer("map-elites", FlakySphere(dim=4), seed=3, lineage=path,
                         strategy_params={"init_size": 100, "batch_size": 50}) as opt:
        result = opt.run(600)
    frame = LineageStore(path, readonly=True).individuals()
    assert frame["id"].tolist() == list(range(600))
    assert frame["batch"].tolist() == [0] * 100 + [b for b in range(1, 11) for _ in range(50)]
    failed = frame[frame["status"] == "failed"]
    assert len(failed) == result.metrics["batch_failed"].sum() > 0
    assert failed["fitness"].isna().all() and failed["error"].notna().all()
    assert (frame.loc[frame["operator"] == "init", ["parent_0", "parent_1"]] == -1).all().all()
    crossed = frame[frame["operator"] == "crossover"]
    assert (crossed["parent_1"] >= 0).all() and len(crossed) > 0
    assert {"measure_0", "measure_1"} <= set(frame)


def test_genomes_are_stored_when_asked_and_read_back(tmp_path) -> None:
    task = qdmod.tasks.Sphere(dim=3)
    with qdmod.Optimizer("ga", task, seed=1, run_dir=tmp_path, lineage_genomes=True) as opt:
        result = opt.run(400)
    store = result.lineage
    row = store.individual(int(result.population["id"].iloc[0]))
    genome = task.representation.deserialize(row["genome"])
    assert np.array_equal(genome, result.population["genome"].iloc[0])
    off = qdmod.Optimizer("ga", task, seed=1, lineage=tmp_path / "off.sqlite")
    off.run(400)
    assert off.lineage_store.individuals(genomes=True)["genome"].isna().all()


def test_ancestry_of_a_hand_built_lineage_with_crossover_and_shared_ancestors(tmp_path) -> None:
    #    0   1        (init)
    #    |\ /|
    #    2 3 |        2 = mut(0), 3 = cx(0, 1)
    #     \ /  \
    #      4    5     4 = cx(2, 3), 5 = mut(1)
    #      |
    #      6          6 = mut(4)
    store = LineageStore(tmp_path / "hand.sqlite", ["x"])
    parents = {0: (-1, -1), 1: (-1, -1), 2: (0, -1), 3: (0, 1), 4: (2, 3), 5: (1, -1),
               6: (4, -1)}
    for batch_index, ids in enumerate([[0, 1], [2, 3], [4, 5], [6]]):
        n = len(ids)
        batch = qdmod.Individuals(
            genomes=np.zeros((n, 1)), parents=np.array([parents[i] for i in ids]),
            operators=np.array(["x"] * n, dtype=object), ids=np.array(ids),
            births=np.full(n, batch_index), fitness=np.array(ids, dtype=float),
            descriptors=np.array(ids, dtype=float)[:, None],
            status=np.full(n, "ok", dtype=object), errors=np.full(n, None, dtype=object),
        )
        store.write_batch(batch, batch_index, evaluation=batch_index + 1,
                          entered=np.array(ids), left=np.array([], dtype=int))
    ancestry = store.ancestry(6)
    assert ancestry["id"].tolist() == [6, 4, 2, 3, 0, 1]
    assert dict(zip(ancestry["id"], ancestry["depth"], strict=True)) == {
        6: 0, 4: 1, 2: 2, 3: 2, 0: 3, 1: 3}
    assert store.ancestry(5)["id"].tolist() == [5, 1]
    assert store.ancestry(0)["id"].tolist() == [0]
    with pytest.raises(KeyError, match="individual 99"):
        store.ancestry(99)


def test_a_run_killed_with_sigkill_leaves_a_readable_store(tmp_path) -> None:
    path = tmp_path / "killed.sqlite"
    script = textwrap.dedent(f"""
        import qdmod
        opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=20), seed=1,
                              lineage={str(path)!r},
                              strategy_params={{"init_size": 500, "batch_size": 500}})
        opt.run(10_000_000)
    """)

    def enough() -> bool:
        with LineageStore(path, readonly=True) as probe:
            return len(probe) >= 20_000

    code = kill_when_ready(script, enough)
    assert code == -signal.SIGKILL
    store = LineageStore(path, readonly=True)
    n = len(store)
    assert n >= 20_000 and n % 500 == 0  # whole batches only
    frame = store.individuals()
    assert frame["id"].tolist() == list(range(n))
    assert store.evaluations == n
    assert len(store.final_population()) > 0


def test_not_a_lineage_store_is_a_clear_error(tmp_path) -> None:
    bogus = tmp_path / "bogus.sqlite"
    bogus.write_text("this is not sqlite at all" * 100)
    with pytest.raises(LineageError, match=r"bogus\.sqlite"):
        LineageStore(bogus, readonly=True)
    with pytest.raises(LineageError, match="no lineage store"):
        LineageStore(tmp_path / "missing.sqlite", readonly=True)


def test_lineage_off_and_existing_store_refused(tmp_path) -> None:
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=1, lineage=False)
    assert opt.run(1200).lineage is None
    first = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=4), seed=1, run_dir=tmp_path)
    first.run(200)
    first.close()  # the run folder's lock is free again, its lineage store is not
    second = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=4), seed=1, run_dir=tmp_path)
    with pytest.raises(FileExistsError, match="already exists"):
        second.run(200)


def test_result_save_copies_the_lineage(tmp_path) -> None:
    result = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4), seed=1).run(1200)
    result.save(tmp_path / "out")
    copy = LineageStore(tmp_path / "out" / "lineage.sqlite", readonly=True)
    pd.testing.assert_frame_equal(copy.individuals(), result.lineage.individuals())
