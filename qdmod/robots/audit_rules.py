"""The audit's rules: its tolerances, its starts and its verdicts, as numbers and names.

:mod:`qdmod.robots.audit` applies them; :mod:`qdmod.robots.cross_engine` extends the
verdicts with the cross-engine one. They live apart so that both can read them without
importing each other.
"""

from __future__ import annotations

#: Largest root displacement (m) of a robot with all amplitudes 0 over
#: :data:`STILL_SECONDS` once it has settled.
STILL_TOLERANCE = 0.01
#: Measured time (s) of the still check, whatever the evaluation's own duration.
STILL_SECONDS = 40.0
#: Settling time (s) before the still check measures: a robot whose joints move to
#: their offsets may tip over and rock for a few seconds, which is real motion.
STILL_SETTLE_SECONDS = 10.0
#: Largest interpenetration (m) of two modules not in contact by construction.
PENETRATION_TOLERANCE = 0.005
#: Largest excess (rad) of a joint angle over the joint limit.
JOINT_TOLERANCE = 0.02
#: Fitness agreement (lucky start, numerics): relative, or absolute (m) if larger.
FITNESS_TOLERANCE = 0.10
FITNESS_FLOOR = 0.02
#: Largest spread of the fitness over the audit's starts, relative to their median
#: (and at least :data:`FITNESS_FLOOR`), of a robot that is not chaotic.
CHAOS_TOLERANCE = 0.30
#: Starts of the audit: moved by this much (m) from the spawn point ...
AUDIT_JITTER = 1e-3
#: ... and turned by up to this much (rad), this many of them.
AUDIT_HEADING_JITTER = 1e-3
AUDIT_STARTS = 5
#: The starts' stream (:func:`~qdmod.robots.starts.jittered_starts`): none of them is
#: a start a robust evaluation used.
AUDIT_STREAM = "audit"
#: Physics steps between two interpenetration checks (8: 30 checks per second).
CHECK_EVERY = 8

#: The verdicts, in the order they are tried; only the last is trusted.
VERDICTS = ("exploit", "chaotic", "lucky start", "numerics-sensitive", "walks")
#: The physical checks, in table order.
CHECKS = ("still", "interpenetration", "joint_limits")
