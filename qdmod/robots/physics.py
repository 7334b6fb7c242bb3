"""The simulator settings a robot's fitness depends on, as one recorded value.

A :class:`Physics` holds every PyBullet setting that can change an evaluation's result:
the time step, the constraint solver's iterations, residual threshold and friction
model, contact ERP and the self-collision mode. Every run records it in its
``config.json`` (``task.physics``), so that results made under different physics are
never mixed silently, and ``qdmod audit`` replays a run's robots under the settings the
run used.

:data:`DEFAULT_PHYSICS` is what qdmod uses (see ``docs/robot-benchmark.md`` for the
study behind it); :data:`LEGACY_PHYSICS` is what qdmod 0.1 used, recorded by no run of
that version (a config without physics settings means these).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from qdmod.checks import check_int, check_non_negative, is_real
from qdmod.robots.collision import LEGACY_LINKS, MODULE_PAIRS, SELF_COLLISION_MODES

#: Physics time step of the paper (s).
TIMESTEP = 1.0 / 240.0


@dataclass(frozen=True)
class Physics:
    """PyBullet settings of a robot simulation.

    Parameters
    ----------
    timestep : float
        Physics step (s).
    solver_iterations : int
        Most constraint-solver iterations per step (``numSolverIterations``).
    residual_threshold : float
        The solver stops early once no constraint row's velocity changes by more than
        the square root of this in an iteration (``solverResidualThreshold``, in
        (m/s)^2; PyBullet's default is 1e-7).
    cone_friction : bool
        Bullet's implicit cone friction (True) or two independent friction directions.
    friction_anchors : bool
        Bullet's friction anchors on every robot link: a contact that sticks corrects
        the tangential drift of its contact point (as contact ERP corrects penetration)
        instead of letting an unconverged friction solve creep.
    rolling_friction : float
        Rolling friction of every robot link (m; ``changeDynamics(rollingFriction)``):
        a contact resists turning about its point with a torque of up to this times its
        normal force. 0.001 (under 1 % of a servo's torque for a whole robot's weight)
        stops robots held still from creeping: a servo stalled against another module
        presses the two together with tens of newtons, feet end at their friction
        limits, and without a rolling constraint the unconverged solve rocks the robot
        on its contacts by about 1 mm/s (``docs/robot-benchmark.md``). 0: none (qdmod
        0.1, and runs recorded before the setting existed).
    contact_erp, friction_erp, joint_erp : float
        Fractions of a contact penetration, of a friction anchor's drift and of a
        joint-limit violation corrected per step (``contactERP``, ``frictionERP``,
        ``erp``; PyBullet's defaults are 0.08, 0.2 and 0.2).
    servo_gain : float or None
        The position servo's proportional rate (1/s): a joint ``e`` rad from its target
        is driven at ``servo_gain * e`` rad/s (capped at the servo's 6.2 rad/s). PyBullet's
        position control takes a gain per *step* (``positionGain``, 0.1 by default), so
        the same gain makes a different servo at another time step; qdmod passes
        ``servo_gain * timestep``. None: PyBullet's default 0.1 per step whatever the step
        (qdmod 0.1). 24/s is that default at 1/240 s.
    self_collision : str
        ``"module-pairs"``: every pair of modules collides except those in contact by
        construction; ``"legacy-links"``: each link skips its parent link (qdmod 0.1).
    max_penetration : float or None
        A contact deeper than this (m) ends the evaluation as "unstable": modules inside
        each other or inside the terrain, which the contact solver would push apart
        explosively. None: not checked (qdmod 0.1).
    base_friction : float or None
        Lateral friction of the robot's base link only (the root module and the modules
        fixed rigidly to it, which qdmod builds as one link); None: the same as every
        other link (:data:`~qdmod.robots.modules.FRICTION`). The original framework left it at
        PyBullet's 0.5 (its ablation ``base-friction``, :mod:`qdmod.paper.ablations`).
        Recorded in :meth:`config` only when set, so configs without it mean None.
    servo_base_length : float or None
        The body rather than the solver: the length (m) of every servo's base box, the
        joint at its far face (:func:`~qdmod.robots.modules.servo_base_box`); None:
        0.055 m, qdmod's boxes end to end, a Rect attached through a servo 0.177 m from
        its parent Rect's centre. The ablation ``original-spacing`` sets 0.021 m, the
        original framework's 0.143 m spacing (without its built-in box overlaps).
        Recorded in :meth:`config` only when set.
    """

    timestep: float = TIMESTEP
    solver_iterations: int = 200
    residual_threshold: float = 1e-7
    cone_friction: bool = False
    friction_anchors: bool = True
    rolling_friction: float = 0.001
    contact_erp: float = 0.08
    friction_erp: float = 0.2
    joint_erp: float = 0.2
    servo_gain: float | None = 24.0
    self_collision: str = MODULE_PAIRS
    max_penetration: float | None = 0.02
    base_friction: float | None = None
    servo_base_length: float | None = None

    def __post_init__(self) -> None:
        """Checks every setting and stores the numbers as floats (the iterations as an int)."""
        if not (is_real(self.timestep) and 0 < self.timestep <= 0.1):
            raise ValueError(f"timestep must be a number of seconds in (0, 0.1], "
                             f"got {self.timestep!r}")
        check_int("solver_iterations", self.solver_iterations, 1)
        check_non_negative("residual_threshold", self.residual_threshold)
        for name in ("cone_friction", "friction_anchors"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        check_non_negative("rolling_friction", self.rolling_friction)
        object.__setattr__(self, "rolling_friction", float(self.rolling_friction))
        for name in ("contact_erp", "friction_erp", "joint_erp"):
            value = getattr(self, name)
            if not (is_real(value) and 0 <= value <= 1):
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.servo_gain is not None:
            check_non_negative("servo_gain", self.servo_gain)
            if self.servo_gain == 0:
                raise ValueError("servo_gain must be positive (or None), got 0")
            object.__setattr__(self, "servo_gain", float(self.servo_gain))
        if self.max_penetration is not None:
            check_non_negative("max_penetration", self.max_penetration)
            object.__setattr__(self, "max_penetration", float(self.max_penetration))
        if self.base_friction is not None:
            check_non_negative("base_friction", self.base_friction)
            object.__setattr__(self, "base_friction", float(self.base_friction))
        if self.servo_base_length is not None:
            if not (is_real(self.servo_base_length) and 0.005 <= self.servo_base_length <= 0.2):
                raise ValueError(f"servo_base_length must be a length in metres in "
                                 f"[0.005, 0.2] (or None), got {self.servo_base_length!r}")
            object.__setattr__(self, "servo_base_length", float(self.servo_base_length))
        if self.self_collision not in SELF_COLLISION_MODES:
            raise ValueError(f"self_collision must be one of {SELF_COLLISION_MODES}, "
                             f"got {self.self_collision!r}")
        object.__setattr__(self, "timestep", float(self.timestep))
        object.__setattr__(self, "solver_iterations", int(self.solver_iterations))
        object.__setattr__(self, "residual_threshold", float(self.residual_threshold))

    @property
    def position_gain(self) -> float:
        """PyBullet's ``positionGain`` of the servos at this time step."""
        return 0.1 if self.servo_gain is None else self.servo_gain * self.timestep

    def refined(self, factor: float, solver_iterations: int | None = None,
                residual_threshold: float | None = None) -> Physics:
        """The same model with a step ``factor`` times smaller.

        The per-step error reductions are converted so that the same fraction of an
        error is corrected per *second* (``factor`` steps of ``e'`` correct what one step
        of ``e`` did: ``e' = 1 - (1 - e) ** (1 / factor)``); the servo gain is per second
        already (qdmod 0.1's per-step gain stays per step). The solver iterations and
        residual threshold stay unless given.

        Parameters
        ----------
        factor : float
            How many times finer the step is (> 0; 2 halves it).
        solver_iterations, residual_threshold : optional
            New solver settings.
        """
        if not (is_real(factor) and factor > 0):
            raise ValueError(f"factor must be a number > 0, got {factor!r}")

        def per_second(erp: float) -> float:
            kept: float = (1.0 - erp) ** (1.0 / factor)
            return 1.0 - kept

        return replace(
            self, timestep=self.timestep / factor,
            solver_iterations=(self.solver_iterations if solver_iterations is None
                               else solver_iterations),
            residual_threshold=(self.residual_threshold if residual_threshold is None
                                else residual_threshold),
            contact_erp=per_second(self.contact_erp),
            friction_erp=per_second(self.friction_erp), joint_erp=per_second(self.joint_erp))

    def strict(self) -> Physics:
        """The finest rung of the audit's ladder: the same model with finer numerics.

        Twice the solver iterations, half the step, a residual threshold a hundred times
        smaller, and the error reductions per second kept (:meth:`refined`).
        """
        return self.refined(2, 2 * self.solver_iterations, self.residual_threshold / 100)

    def engine_parameters(self) -> dict[str, Any]:
        """Keyword arguments of ``pybullet.setPhysicsEngineParameter``."""
        return {
            "fixedTimeStep": self.timestep,
            "numSolverIterations": self.solver_iterations,
            "solverResidualThreshold": self.residual_threshold,
            "enableConeFriction": int(self.cone_friction),
            "contactERP": self.contact_erp,
            "frictionERP": self.friction_erp,
            "erp": self.joint_erp,
        }

    def config(self) -> dict[str, Any]:
        """Plain JSON-able settings (what ``config.json`` records).

        ``base_friction`` and ``servo_base_length`` are left out while they are None (the
        configs recorded before they existed stay the configs of the same physics).
        """
        config = asdict(self)
        for name in ("base_friction", "servo_base_length"):
            if config[name] is None:
                del config[name]
        return config

    @classmethod
    def from_config(cls, config: dict[str, Any] | None, timestep: float | None = None
                    ) -> Physics:
        """The settings a run recorded.

        None (a run of qdmod 0.1) gives :data:`LEGACY_PHYSICS` with that run's ``timestep``.
        A config without ``rolling_friction`` was recorded before that setting existed,
        when robots had none: it means 0.

        Raises
        ------
        ValueError
            On unknown keys or invalid values.
        """
        if config is None:
            legacy = LEGACY_PHYSICS
            return legacy if timestep is None else replace(legacy, timestep=timestep)
        if not isinstance(config, dict):
            raise ValueError(f"physics settings must be a mapping, got {config!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise ValueError(f"unknown physics settings {unknown}; known: {sorted(known)}")
        return cls(**{"rolling_friction": 0.0, **config})

    def describe(self) -> str:
        """One line: ``1/240 s, 20 iterations, ...``."""
        gain = "0.1 per step" if self.servo_gain is None else f"{self.servo_gain:g}/s"
        rolling = (f", rolling friction {self.rolling_friction:g} m"
                   if self.rolling_friction else "")
        hz = 1.0 / self.timestep
        step = f"1/{hz:.0f} s" if abs(hz - round(hz)) < 1e-6 else f"{self.timestep:g} s"
        return (f"step {step}, {self.solver_iterations} solver iterations "
                f"(residual {self.residual_threshold:g}), "
                f"{'cone' if self.cone_friction else 'two-direction'} friction"
                f"{' with anchors' if self.friction_anchors else ''}"
                f"{rolling}, "
                f"contact ERP {self.contact_erp:g}, "
                + (f"root friction {self.base_friction:g}, "
                   if self.base_friction is not None else "")
                + f"servo gain {gain}, "
                + (f"servo base {self.servo_base_length:g} m, "
                   if self.servo_base_length is not None else "")
                + f"self-collision {self.self_collision}")


def physics_of_task(task_config: dict[str, Any]) -> Physics:
    """The physics settings recorded in a locomotion task's config.

    A config without ``physics`` is from qdmod 0.1, which recorded only the time step:
    it means :data:`LEGACY_PHYSICS` with that step.

    Raises
    ------
    ValueError
        If the task ran on another engine than PyBullet (its ``engine``): its settings
        are not PyBullet's, and its robots are not to be replayed in PyBullet as if
        they were.
    """
    engine = task_config.get("engine", "pybullet")
    if engine != "pybullet":
        raise ValueError(f"the task ran on the {engine!r} engine, not PyBullet: its "
                         f"physics is not a qdmod.robots.Physics (the settings of either "
                         f"engine: qdmod.robots.engines.settings_of_task)")
    if "physics" in task_config:
        return Physics.from_config(task_config["physics"])
    return Physics.from_config(None, task_config.get("timestep"))


#: What qdmod 0.1 simulated with: 20 iterations, each link skipping its parent link.
LEGACY_PHYSICS = Physics(solver_iterations=20, residual_threshold=1e-7, cone_friction=False,
                         friction_anchors=False, rolling_friction=0.0, contact_erp=0.08,
                         friction_erp=0.2, joint_erp=0.2, servo_gain=None,
                         self_collision=LEGACY_LINKS, max_penetration=None)
#: qdmod's settings (chosen in ``docs/robot-benchmark.md``).
DEFAULT_PHYSICS = Physics()
