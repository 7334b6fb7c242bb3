"""The cross-engine check: a robot trusted in one engine must walk in the other too.

A robot evolved in one simulator may walk only through that simulator's artefacts. The
cross-engine audit (``qdmod audit RUN --engine other``) audits each robot in the run's
own engine and again in the other one, with that engine's default settings
(:func:`~qdmod.robots.engines.default_settings`), and compares:

* the robot's own verdict stays whatever it is unless it is *walks*;
* a robot that walks in its own engine is **engine-specific** (never trusted) if its
  audit in the other engine is not *walks*, or if the ratio of the two medians over the
  audit's starts lies outside :data:`MUJOCO_OVER_PYBULLET` (MuJoCo's median over
  PyBullet's, whichever engine the run used; unless both medians are within
  :data:`~qdmod.robots.audit.FITNESS_FLOOR`: a robot that stays put in both).

The two engines model contacts and servos differently, so the same gait covers a
different distance in each: the band is the spread of that ratio measured on robots
that walk in both (``benchmarks/results/cross-engine/``), not 1 ± a tolerance.
"""

from __future__ import annotations

import math
from typing import Any

from qdmod.robots.audit_rules import FITNESS_FLOOR, VERDICTS

#: The verdict of a robot that walks in its own engine and not in the other.
ENGINE_SPECIFIC = "engine-specific"
#: The verdicts of a cross-engine audit, in the order they are tried.
CROSS_ENGINE_VERDICTS = (*VERDICTS[:-1], ENGINE_SPECIFIC, VERDICTS[-1])
#: MuJoCo's median fitness over PyBullet's that a robot trusted in both engines may
#: have: within a factor of two of the typical ratio, 0.9. Measured on the 33 elites that
#: walk in both (``benchmarks/results/cross-engine``: 10 of PyBullet runs and 6 of MuJoCo
#: runs there, 17 of the MuJoCo study's runs): 0.33 to 1.53, median 0.93, 31 inside.
MUJOCO_OVER_PYBULLET = (0.45, 1.8)
#: Columns of the other engine's audit kept in the cross-engine row.
OTHER_COLUMNS = ("median_fitness", "spread", "verdict", "why")


def engine_ratio(own_median: float, other_median: float) -> float:
    """Other-engine over own-engine median fitness.

    NaN unless both are finite and the own one is positive.
    """
    if not (math.isfinite(own_median) and math.isfinite(other_median)) or own_median <= 0:
        return math.nan
    return other_median / own_median


def ratio_band(other_engine: str,
               band: tuple[float, float] = MUJOCO_OVER_PYBULLET) -> tuple[float, float]:
    """The bounds of other / own median fitness for a run audited in ``other_engine``.

    ``band`` is MuJoCo over PyBullet; a MuJoCo run audited in PyBullet gets its inverse.
    """
    low, high = band
    return (low, high) if other_engine == "mujoco" else (1.0 / high, 1.0 / low)


def cross_engine_row(own: dict[str, Any], other: dict[str, Any], other_engine: str,
                     band: tuple[float, float] = MUJOCO_OVER_PYBULLET) -> dict[str, Any]:
    """One robot's audit row with the other engine's audit joined, and its verdict.

    Parameters
    ----------
    own, other : dict
        :meth:`~qdmod.robots.audit.RobotAudit.row` in the run's engine and in the other.
    other_engine : str
        The other engine's name.
    band : tuple of float
        MuJoCo over PyBullet (:data:`MUJOCO_OVER_PYBULLET`).

    Returns
    -------
    dict
        ``own`` with ``own_verdict`` (its verdict in its own engine), ``other_engine``,
        ``other_<column>`` for :data:`OTHER_COLUMNS`,
        ``engine_ratio``, ``engine_specific``, and ``verdict`` / ``trusted`` / ``why``
        updated.
    """
    row = dict(own)
    row["own_verdict"] = own["verdict"]
    row["other_engine"] = other_engine
    for column in OTHER_COLUMNS:
        row[f"other_{column}"] = other.get(column)
    ratio = engine_ratio(float(own["median_fitness"]), float(other["median_fitness"]))
    row["engine_ratio"] = ratio
    low, high = ratio_band(other_engine, band)
    reasons = []
    if other["verdict"] != VERDICTS[-1]:
        reasons.append(f"{other['verdict']} in {other_engine}"
                       + (f" ({other['why']})" if other.get("why") else ""))
    medians = (float(own["median_fitness"]), float(other["median_fitness"]))
    still_in_both = all(math.isfinite(m) and abs(m) <= FITNESS_FLOOR for m in medians)
    if not still_in_both and not (math.isfinite(ratio) and low <= ratio <= high):
        reasons.append(f"{other_engine} median {float(other['median_fitness']):.3f} m is "
                       f"{ratio:.2f}x the own engine's (band {low:g} to {high:g})")
    specific = own["verdict"] == VERDICTS[-1] and bool(reasons)
    row["engine_specific"] = specific
    if specific:
        row["verdict"] = ENGINE_SPECIFIC
        row["trusted"] = False
        row["why"] = "; ".join(reasons)
    return row
