"""`import qdmod` loads pyribs, pymoo, DEAP, numba, PyBullet and pandas only on first use
(issue 29, item 8). Behaviour, not timing: benchmarks/import_time.py measures the time."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

LAZY = ("ribs", "pymoo", "deap", "numba", "pybullet", "pandas")


def loaded_after(code: str) -> list[str]:
    """The packages of LAZY in sys.modules after running ``code`` in a fresh interpreter."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted(m for m in {LAZY!r} if m in sys.modules)))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=False, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_import_qdmod_loads_none_of_the_heavy_packages() -> None:
    assert loaded_after("import qdmod") == []


def test_looking_at_what_qdmod_offers_loads_none_of_them() -> None:
    code = """
import qdmod
qdmod.strategies.available_strategies()
qdmod.tasks.available_tasks()
dir(qdmod.strategies)
qdmod.tasks.make("sphere", dim=3)
qdmod.Optimizer, qdmod.Result, qdmod.DescriptorSpace, qdmod.strategies.Strategy
"""
    assert loaded_after(code) == []


def test_a_map_elites_run_loads_pyribs_on_first_use() -> None:
    code = """
import tempfile
import qdmod
with tempfile.TemporaryDirectory() as tmp:
    opt = qdmod.Optimizer(strategy="map-elites", task=qdmod.tasks.Sphere(dim=3), seed=1,
                          strategy_params={"init_size": 10, "batch_size": 10},
                          run_dir=tmp, lineage=False)
    result = opt.run(evaluations=30)
    opt.close()
    assert type(result.archive).__module__.startswith("ribs.archives")
    assert len(result.archive) > 0
"""
    loaded = loaded_after(code)
    assert "ribs" in loaded and "numba" in loaded
    assert "pymoo" not in loaded and "deap" not in loaded


@pytest.mark.parametrize(("strategy", "package"), [("nsga2", "pymoo"), ("ga", "deap")])
def test_population_strategies_load_their_package_when_made(strategy: str,
                                                            package: str) -> None:
    code = f"""
import qdmod
qdmod.strategies.make_strategy({strategy!r})
"""
    assert package in loaded_after(code)


def test_the_lazy_names_are_the_real_classes() -> None:
    import qdmod
    from qdmod.strategies.curiosity_emitter import CuriosityEmitter
    from qdmod.strategies.ga import GA
    from qdmod.strategies.map_elites import MapElites
    from qdmod.strategies.nsga2 import NSGA2

    assert qdmod.strategies.MapElites is MapElites
    assert qdmod.strategies.GA is GA and qdmod.strategies.NSGA2 is NSGA2
    assert qdmod.strategies.CuriosityEmitter is CuriosityEmitter
    assert qdmod.strategies.strategy_class("qdsa") is MapElites
    assert qdmod.strategies.strategy_class("sofo") is GA
    assert {"map-elites", "nsga2", "ga"} <= set(qdmod.strategies.available_strategies())
    assert "qdsa" in qdmod.strategies.available_strategies()["map-elites"]
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        _ = qdmod.strategies.Nope
