"""Robots held still stay put: no creep of a still robot over 40 s once settled.

The creepers are robots of the 300-robot scan of ``benchmarks/still_robots.py`` (seed
2026) that crept steadily without rolling friction (drift 10 / 20 / 40 s after the
10 s settle, mm): robot 15 (17 modules, 8 servos) 6.5 / 14.7 / 31.3, robot 81 (7, 4)
19.2 / 36.7 / 36.7, robot 13 (15, 6) 2.1 / 4.5 / 10.3 and robot 278 (14, 4)
1.2 / 2.4 / 4.9. Each has a servo stalled against another module, pressing the two
together with 30 to 40 N (see ``docs/robot-benchmark.md``).
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from benchmarks.still_robots import CREEP_TOLERANCE, SEED, still_drift, still_robot
from qdmod.robots.physics import DEFAULT_PHYSICS
from qdmod.robots.simulation import World

#: Indices of the scan's creepers (see the module docstring).
CREEPERS = (15, 81, 13, 278)
#: A seeded sample of the scan's other robots (2 to 9 modules).
SAMPLE = (0, 1, 3, 4, 5, 7, 19, 20, 21, 22)


@pytest.fixture(scope="module")
def world():
    with World("flat") as made:
        yield made


@pytest.mark.parametrize("index", CREEPERS)
def test_the_creepers_stay_put(world, index: int) -> None:
    _, _, morphology = still_robot(SEED, index)
    row = still_drift(world, morphology)
    assert row["status"] == "ok"
    assert row["fitness"] < CREEP_TOLERANCE, row


def test_a_seeded_sample_of_random_robots_stays_put(world) -> None:
    rows = [still_drift(world, still_robot(SEED, i)[2]) for i in SAMPLE]
    assert all(r["status"] == "ok" for r in rows)
    assert max(r["fitness"] for r in rows) < CREEP_TOLERANCE, rows


def test_rolling_friction_is_recorded_and_old_configs_mean_none() -> None:
    assert DEFAULT_PHYSICS.rolling_friction == 0.001
    config = DEFAULT_PHYSICS.config()
    assert type(DEFAULT_PHYSICS).from_config(config) == DEFAULT_PHYSICS
    del config["rolling_friction"]
    assert type(DEFAULT_PHYSICS).from_config(config) == replace(DEFAULT_PHYSICS,
                                                                rolling_friction=0.0)
    assert DEFAULT_PHYSICS.strict().rolling_friction == DEFAULT_PHYSICS.rolling_friction
    assert "rolling friction 0.001 m" in DEFAULT_PHYSICS.describe()
