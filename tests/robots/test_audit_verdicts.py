"""The audit's verdicts from their numbers: which applies, in which order.

The replays behind the numbers are tested on known robots in
``tests/robots/test_audit_known_robots.py``.
"""

from __future__ import annotations

import math

import pytest

from qdmod.robots.audit import CHECKS, VERDICTS, RobotAudit, audit_starts, ladder
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.physics import DEFAULT_PHYSICS
from qdmod.robots.starts import NOMINAL

RUNGS = [label for label, _ in ladder(DEFAULT_PHYSICS)]


def audit(starts=(0.50, 0.52, 0.49, 0.51, 0.50), rungs=(0.50, 0.51, 0.49),
          recorded=0.50, still=0.001, passed=None, unstable=0) -> RobotAudit:
    """A RobotAudit with the given numbers (a steady walker by default)."""
    median = sorted(starts)[len(starts) // 2]
    return RobotAudit(recorded, median, still, tuple(starts), median,
                      max(starts) - min(starts), dict(zip(RUNGS, rungs, strict=True)),
                      0.0, None, -0.1, 3.0, "ok", [],
                      passed or {c: True for c in CHECKS}, unstable)


def test_a_steady_walker_walks() -> None:
    result = audit()
    assert result.verdict == "walks" and result.trusted and result.reasons == []


@pytest.mark.parametrize("check", CHECKS)
def test_a_failed_physical_check_is_an_exploit(check) -> None:
    result = audit(passed={c: c != check for c in CHECKS})
    assert result.verdict == "exploit" and not result.trusted
    assert result.reasons == [f"{check} failed"]


def test_an_unstable_replay_is_an_exploit() -> None:
    assert audit(unstable=1).verdict == "exploit"


def test_fitness_falling_at_every_rung_is_an_exploit_and_jumping_is_not() -> None:
    falling = audit(rungs=(0.40, 0.30, 0.05))
    assert falling.falls_with_numerics and falling.verdict == "exploit"
    jumping = audit(rungs=(0.40, 0.55, 0.05))        # the 0.853 m robot's kind of ladder
    assert not jumping.falls_with_numerics and jumping.verdict == "numerics-sensitive"
    small = audit(rungs=(0.49, 0.48, 0.47))          # falls, but within the tolerance
    assert small.verdict == "walks"


def test_a_spread_over_30_percent_is_chaotic_before_lucky_or_sensitive() -> None:
    chaotic = audit(starts=(0.24, 0.85, 0.50, 0.60, 0.40), recorded=0.853,
                    rungs=(0.2, 0.8, 0.025))
    assert chaotic.chaotic and chaotic.lucky_start and chaotic.verdict == "chaotic"
    tiny = audit(starts=(0.010, 0.025, 0.015, 0.020, 0.012), recorded=0.015,
                 rungs=(0.015, 0.015, 0.015))    # 100 % of a walk shorter than the floor
    assert not tiny.chaotic and tiny.verdict == "walks"


def test_a_recorded_fitness_far_from_the_median_is_a_lucky_start() -> None:
    lucky = audit(starts=(0.073, 0.081, 0.075, 0.078, 0.076), recorded=0.496,
                  rungs=(0.076, 0.077, 0.075))   # the GA's best at seed 2
    assert lucky.verdict == "lucky start"
    assert "recorded 0.496 m" in lucky.reasons[0]
    no_record = audit(recorded=math.nan)         # judged on the nominal replay instead
    assert no_record.reference == no_record.fitness == 0.50


def test_an_unstable_rung_is_numerics_sensitive() -> None:
    assert audit(rungs=(0.5, math.nan, 0.5)).verdict == "numerics-sensitive"


def test_verdicts_are_tried_in_their_documented_order() -> None:
    assert VERDICTS == ("exploit", "chaotic", "lucky start", "numerics-sensitive", "walks")
    both = audit(starts=(0.1, 0.9, 0.5, 0.5, 0.5), passed={c: False for c in CHECKS})
    assert both.verdict == "exploit"


def test_audit_starts_are_1_mm_away_and_new() -> None:
    starts = audit_starts(two_servo_walker())
    assert len(starts) == 5 and NOMINAL not in starts
    assert all(math.hypot(s.dx, s.dy) == pytest.approx(1e-3) for s in starts)


def test_the_ladder_refines_the_step_and_ends_at_strict() -> None:
    rungs = [physics for _, physics in ladder(DEFAULT_PHYSICS)]
    assert [round(1 / r.timestep) for r in rungs] == [360, 480, 480]
    assert [r.solver_iterations for r in rungs] == [200, 200, 400]
    assert rungs[-1] == DEFAULT_PHYSICS.strict()
