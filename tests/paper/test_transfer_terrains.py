"""The transfer terrains are sized so that robots reach them, and a transfer that never
met its terrain is an error in the report, not a finding."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pandas as pd
import pytest

from qdmod.paper import findings as check
from qdmod.paper.plan import plan
from qdmod.paper.report import _transfer
from qdmod.paper.scales import SCALES
from qdmod.paper.transfer_terrains import HORIZONTAL, first_feature, transfer_terrain_params
from qdmod.robots.terrains import TERRAINS, make_terrain


@pytest.mark.parametrize("kind", ["wall", "ripple"])
@pytest.mark.parametrize("distance", [0.05, 0.25, 0.8])
def test_the_first_feature_is_where_the_scale_puts_it(kind: str, distance: float) -> None:
    params = transfer_terrain_params(kind, distance)
    assert first_feature(kind, params) == pytest.approx(distance, abs=1e-6)
    terrain, default = make_terrain(kind, **params), TERRAINS[kind]()
    factor = params[HORIZONTAL[kind][0]] / getattr(default, HORIZONTAL[kind][0])
    for field in fields(default):
        value, before = getattr(terrain, field.name), getattr(default, field.name)
        if field.name in HORIZONTAL[kind]:
            assert value == pytest.approx(before * factor, abs=1e-6), field.name
        else:  # heights, thickness, rings, extent: as the default
            assert value == before, field.name


def test_a_bad_distance_or_terrain_is_named() -> None:
    with pytest.raises(ValueError, match=r"feature_distance must be positive, got -0\.1"):
        transfer_terrain_params("wall", -0.1)
    with pytest.raises(ValueError, match="terrain 'flat' has no feature"):
        transfer_terrain_params("flat", 0.2)
    with pytest.raises(ValueError, match="terrain 'wall'"):  # the wall beyond the extent
        transfer_terrain_params("wall", 10.0)


def test_every_scale_sizes_its_transfer_terrains() -> None:
    for scale in SCALES.values():
        for spec in plan(scale, ("transfer",)):
            if spec.experiment != "transfer":
                continue
            params = spec.task_params.get("terrain_params", {})
            expected = (first_feature(spec.terrain) if scale.feature_distance is None
                        else scale.feature_distance)
            assert first_feature(spec.terrain, params) == pytest.approx(expected, abs=1e-6)


def _transfer_table(met: int) -> pd.DataFrame:
    rows = [{"experiment": "transfer", "terrain": "ripple", "group": group,
             "strategy": group.rstrip("†"), "best_fitness": 0.1 + 0.01 * rep,
             "coverage_reachable": 0.5, "met_terrain": met, "first_robots": 10}
            for group in ("SOFO", "MOFD", "QDSA", "SOFO†", "MOFD†") for rep in range(2)]
    return pd.DataFrame(rows)


def test_a_transfer_whose_robots_never_met_the_terrain_is_an_error(tmp_path: Path) -> None:
    lines, found = _transfer(_transfer_table(met=0), plan(SCALES["smoke"]), tmp_path, ("png",))
    text = "\n".join(lines)
    assert "**Error: the transfer to ripple measured nothing" in text
    assert "Robots that met the terrain: 0 of the 100" in text
    assert [f.verdict for f in found] == [check.NOT_MEASURED, check.NOT_MEASURED]
    lines, found = _transfer(_transfer_table(met=3), plan(SCALES["smoke"]), tmp_path, ("png",))
    assert "Error" not in "\n".join(lines)
    assert check.NOT_MEASURED not in [f.verdict for f in found]
