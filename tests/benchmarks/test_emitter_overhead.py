"""benchmarks/emitter_overhead.py and benchmarks/import_time.py at small sizes."""

from __future__ import annotations

from benchmarks.emitter_overhead import (
    EMITTERS,
    emitter_overhead_measurements,
    emitter_overhead_runs,
    emitter_overhead_summary,
)
from benchmarks.import_time import LAZY, import_once, import_time_measurements
from benchmarks.parts import PARTS


def test_every_emitter_is_timed_in_every_configuration_with_ratios_to_gaussian() -> None:
    runs = emitter_overhead_runs(evaluations=700, repeats=2)
    summary = emitter_overhead_summary(runs)
    assert set(summary.index.get_level_values("emitter_name")) == set(EMITTERS)
    assert (summary["us_per_batch"] > 0).all()
    gaussian = summary.xs("gaussian", level="emitter_name")
    assert (gaussian["ratio"] == 1).all()
    rows = emitter_overhead_measurements(runs)
    targets = [row for row in rows if row.target is not None]
    assert len(targets) == 2 * len(summary) // 3  # curiosity and uniform per configuration
    assert "emitter" in PARTS and "import" in PARTS


def test_import_time_reports_the_lazy_packages_as_not_loaded() -> None:
    figures = import_once("qdmod")
    assert figures["seconds"] > 0
    assert not set(figures["loaded"]) & set(LAZY)
    rows = import_time_measurements({"qdmod": 0.5, "numpy": 0.1, "nothing": 0.0,
                                     "qdmod_all": [0.5], "loaded": ["scipy"], "load": 1.0})
    assert rows[0].within_target and rows[2].value == 0 and rows[2].within_target
    rows = import_time_measurements({"qdmod": 0.5, "numpy": 0.1, "nothing": 0.0,
                                     "qdmod_all": [0.5], "loaded": ["scipy", "pandas"],
                                     "load": 1.0})
    assert rows[2].value == 1 and not rows[2].within_target  # a lazy package loaded
