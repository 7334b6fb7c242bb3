"""benchmarks/batch_profile.py at a small size: every part timed, nested inside its parent."""

from __future__ import annotations

import pytest

from benchmarks.batch_profile import QDMOD_PARTS, qdmod_profile, raw_profile, timers
from qdmod.optimizer import Optimizer


def test_qdmod_parts_are_all_timed_and_nest_inside_their_parents() -> None:
    before = Optimizer.step
    profile = qdmod_profile(batches=20)
    assert Optimizer.step is before  # the timers are gone
    assert list(profile) == [label for label, _, _ in QDMOD_PARTS]
    assert all(value > 0 for value in profile.values())
    inside = {"batch (Optimizer.step)": ["  ask", "  evaluate", "  tell"],
              "  ask": ["    draw parents", "    mutate"],
              "  evaluate": ["    the sphere itself", "    validation"],
              "  tell": ["    strategy.tell", "    metrics row"],
              "    strategy.tell": ["      archive.add", "      every cell's elite id",
                                    "      curiosity credit"]}
    for parent, children in inside.items():
        assert sum(profile[c] for c in children) < profile[parent], parent


def test_the_raw_loop_is_timed_whole_and_by_part() -> None:
    profile = raw_profile(batches=20)
    parts = ["  ask (scheduler.ask)", "  evaluate (the sphere)", "  tell (scheduler.tell)"]
    assert all(profile[p] > 0 for p in parts)
    assert sum(profile[p] for p in parts) < profile["batch (the loop)"]
    assert profile["      archive.add"] < profile["  tell (scheduler.tell)"]


def test_the_timers_are_removed_when_the_measured_code_raises() -> None:
    before = Optimizer.step
    with pytest.raises(RuntimeError, match="stop"), timers(QDMOD_PARTS) as seconds:
        assert Optimizer.step is not before
        raise RuntimeError("stop")
    assert Optimizer.step is before and dict(seconds) == {}
