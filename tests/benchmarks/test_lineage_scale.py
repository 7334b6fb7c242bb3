"""benchmarks/lineage_scale.py at a small size: a real store, real queries, its rows."""

from __future__ import annotations

from pathlib import Path

from benchmarks.lineage_scale import lineage_scale_figures, lineage_scale_measurements, write_store
from qdmod.lineage import LineageStore


def test_the_synthetic_store_is_a_map_elites_lineage(tmp_path: Path) -> None:
    path = tmp_path / "lineage.sqlite"
    figures = write_store(path, individuals=1000, cells=20, seed=2, pool=20)
    assert figures["individuals"] == 1000 and figures["batches"] == 5
    with LineageStore(path, readonly=True) as store:
        assert store.verify() == 5 and len(store) == 1000
        archive = store.final_population(genomes=True)
        assert 0 < len(archive) <= 20  # one elite per cell at most
        assert archive["genome"].str.startswith('{"format": "qdmod.morphology"').all()
        late = store.ancestry(999)
        assert late["depth"].max() >= 1 and (late["id"] < 999).sum() == len(late) - 1


def test_the_benchmark_reports_every_row_with_its_target() -> None:
    figures = lineage_scale_figures(individuals=1000, cells=20, seed=2, pool=20)
    assert figures["leftovers"] == []  # closing the store leaves no -wal or -shm
    rows = lineage_scale_measurements(figures)
    by_name = {row.measurement.split(":")[0]: row for row in rows}
    assert by_name["file size"].value * 1e6 == figures["file_bytes"]
    assert by_name["file size"].target is not None
    assert 100 < by_name["bytes per individual"].value < 2000
    assert all(row.value >= 0 for row in rows)
    assert figures["population_ancestry"]["sizes"][0] > 0
