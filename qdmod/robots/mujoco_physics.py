"""The MuJoCo settings a robot's fitness depends on, as one recorded value.

A :class:`MujocoPhysics` holds every MuJoCo setting that qdmod's MuJoCo model writes
(:mod:`qdmod.robots.mujoco_model` writes each of them into the model explicitly, so a
change of MuJoCo's own defaults cannot change a model): the time step and integrator,
the constraint solver, the contact model (friction, ``condim``, ``solref``/``solimp``),
the servo model (gains, force cap, armature, speed cap) and the instability limit. A
run on the MuJoCo engine records it in its ``config.json`` (``task.mujoco``) with the
MuJoCo version, so results of different engines or settings are never pooled.

:data:`DEFAULT_MUJOCO_PHYSICS` are the settings the MuJoCo study chose
(``benchmarks/results/mujoco-study``, ``docs/robot-benchmark.md``, "A second engine:
MuJoCo"): stiffer contacts than MuJoCo's own defaults, on which evolved elites pass the
audit's checks.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from types import ModuleType
from typing import Any

from qdmod.checks import check_int, check_non_negative, is_real
from qdmod.optional import require
from qdmod.robots.modules import FRICTION
from qdmod.robots.physics import TIMESTEP

#: Integrators qdmod offers, by MJCF name.
INTEGRATORS = ("Euler", "implicitfast", "implicit", "RK4")
#: Constraint solvers, by MJCF name.
SOLVERS = ("Newton", "CG", "PGS")
#: Friction cones, by MJCF name.
CONES = ("pyramidal", "elliptic")
#: MuJoCo's default contact ``solref`` (time constant s, damping ratio).
MUJOCO_SOLREF = (0.02, 1.0)
#: MuJoCo's default contact ``solimp`` (dmin, dmax, width m, midpoint, power).
MUJOCO_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
#: qdmod's contact ``solref``: a 0.01 s time constant (at least twice the 1/240 s step,
#: as MuJoCo requires), critically damped.
DEFAULT_SOLREF = (0.01, 1.0)
#: qdmod's contact ``solimp``: an impedance of 0.95 rising to 0.99 over 1 mm.
DEFAULT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)


def require_mujoco() -> ModuleType:
    """The ``mujoco`` module, or a one-line error naming the ``qdmod[mujoco]`` extra."""
    return require("mujoco", extra="mujoco", purpose="the MuJoCo engine (engine='mujoco')")


def _floats(name: str, value: Any, n: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite floats, or a ValueError naming ``name``."""
    try:
        items = tuple(value)
    except TypeError:
        items = ()
    if len(items) != n or not all(is_real(v) for v in items):
        raise ValueError(f"{name} must be {n} numbers, got {value!r}")
    return tuple(float(v) for v in items)


@dataclass(frozen=True)
class MujocoPhysics:
    """MuJoCo settings of a robot simulation.

    Parameters
    ----------
    timestep : float
        Physics step (s); 1/240 s as the PyBullet default.
    integrator : str
        One of :data:`INTEGRATORS`. ``"implicitfast"`` integrates the servos' velocity
        feedback (``kv``) implicitly, which keeps light links with a stiff servo stable.
    solver : str
        One of :data:`SOLVERS` (MuJoCo's default Newton converges in about 1.2
        iterations on these robots).
    iterations, ls_iterations : int
        Most solver and line-search iterations per step (MuJoCo's 100 and 50).
    tolerance : float
        Solver tolerance (MuJoCo's 1e-8).
    cone : str
        Friction cone, one of :data:`CONES` (MuJoCo's default pyramidal).
    friction : float
        Sliding friction of every geom, robot and terrain. MuJoCo combines the two
        geoms' coefficients by their maximum, PyBullet multiplies them, so 0.81 gives
        every contact the coefficient it has in PyBullet (0.9 x 0.9, robot on terrain
        and robot on robot alike).
    condim : int
        Contact dimensionality: 3 (sliding friction only; PyBullet's rolling friction
        of 0.001 m is not modelled), 4 (plus torsional) or 6 (plus rolling).
    torsional_friction, rolling_friction : float
        The geoms' torsional and rolling friction coefficients (m), used with
        ``condim`` 4 and 6 (MuJoCo's defaults 0.005 and 0.0001). PyBullet's robots have
        a rolling friction of 0.001 m (:attr:`qdmod.robots.physics.Physics.rolling_friction`).
    solref : tuple of float
        Contact ``solref`` (time constant s, damping ratio): :data:`DEFAULT_SOLREF`,
        twice as stiff as MuJoCo's own :data:`MUJOCO_SOLREF`.
    solimp : tuple of float
        Contact ``solimp`` (dmin, dmax, width m, midpoint, power): :data:`DEFAULT_SOLIMP`
        (MuJoCo's own is :data:`MUJOCO_SOLIMP`). With MuJoCo's own contacts, elites
        evolved in MuJoCo press modules 10 mm into each other and feet 9 mm into the
        ground; with these, at most 4.2 and 1.7 mm (``benchmarks/results/mujoco-study``).
    armature : float
        Rotor inertia added to every servo joint (kg m^2). A Dynamixel AX-18's motor
        seen through its 1:254 gear has about this much; PyBullet models none.
    servo_gain : float
        The position servo's proportional rate (1/s), as
        :attr:`qdmod.robots.physics.Physics.servo_gain`: a joint ``e`` rad from its
        target is driven towards ``servo_gain * e`` rad/s.
    servo_kv : float
        Velocity gain (N m s/rad) of the position actuator. MuJoCo's actuator is a
        spring-damper, ``kp * e - kv * qdot`` with ``kp = servo_gain * servo_kv``, that
        is ``kv * (servo_gain * e - qdot)``: PyBullet's velocity servo with a finite
        stiffness (a load of 1 N m costs ``1 / kp`` rad, 1.2 degrees at the defaults)
        where PyBullet's motor constraint is rigid up to its torque.
    max_torque : float
        The actuator's force range (N m), :data:`~qdmod.robots.modules.MAX_TORQUE`.
        MuJoCo clamps the actuator force outside its constraint solver, PyBullet
        inside.
    velocity_cap : float or None
        The servo's speed cap (rad/s, :data:`~qdmod.robots.modules.MAX_VELOCITY`):
        each step the actuator's target is moved to within ``velocity_cap /
        servo_gain`` rad of the joint, so the velocity the servo drives towards is
        capped as in PyBullet. It is a feedback the Python loop computes from the
        joint angles each step (an open-loop ``mujoco.rollout`` cannot express it);
        the joint can still exceed it under load or gravity (PyBullet's cap is on the
        motor constraint's target too). None: no cap (targets are the wave's).
    max_penetration : float or None
        A contact deeper than this (m) ends the evaluation as "unstable", as
        :attr:`qdmod.robots.physics.Physics.max_penetration`. None: not checked.
    """

    timestep: float = TIMESTEP
    integrator: str = "implicitfast"
    solver: str = "Newton"
    iterations: int = 100
    ls_iterations: int = 50
    tolerance: float = 1e-8
    cone: str = "pyramidal"
    friction: float = round(FRICTION * FRICTION, 12)
    condim: int = 3
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001
    solref: tuple[float, float] = DEFAULT_SOLREF
    solimp: tuple[float, float, float, float, float] = DEFAULT_SOLIMP
    armature: float = 0.005
    servo_gain: float = 24.0
    servo_kv: float = 2.0
    max_torque: float = 1.8
    velocity_cap: float | None = 6.2
    max_penetration: float | None = 0.02

    def __post_init__(self) -> None:
        """Checks every setting and stores numbers as floats, tuples as tuples."""
        if not (is_real(self.timestep) and 0 < self.timestep <= 0.1):
            raise ValueError(f"timestep must be a number of seconds in (0, 0.1], "
                             f"got {self.timestep!r}")
        for name, valid in (("integrator", INTEGRATORS), ("solver", SOLVERS),
                            ("cone", CONES)):
            if getattr(self, name) not in valid:
                raise ValueError(f"{name} must be one of {valid}, got {getattr(self, name)!r}")
        check_int("iterations", self.iterations, 1)
        check_int("ls_iterations", self.ls_iterations, 1)
        if self.condim not in (3, 4, 6) or isinstance(self.condim, bool):
            raise ValueError(f"condim must be 3, 4 or 6, got {self.condim!r}")
        for name in ("tolerance", "friction", "armature", "torsional_friction",
                     "rolling_friction"):
            check_non_negative(name, getattr(self, name))
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("servo_gain", "servo_kv", "max_torque"):
            value = getattr(self, name)
            check_non_negative(name, value)
            if value == 0:
                raise ValueError(f"{name} must be positive, got 0")
            object.__setattr__(self, name, float(value))
        for name in ("velocity_cap", "max_penetration"):
            value = getattr(self, name)
            if value is not None:
                check_non_negative(name, value)
                if name == "velocity_cap" and value == 0:
                    raise ValueError("velocity_cap must be positive (or None), got 0")
                object.__setattr__(self, name, float(value))
        solref = _floats("solref", self.solref, 2)
        solimp = _floats("solimp", self.solimp, 5)
        if solref[0] <= 0 or solref[1] <= 0:
            raise ValueError(f"solref must be a positive time constant and damping ratio, "
                             f"got {self.solref!r}")
        if not (0 < solimp[0] <= solimp[1] < 1 and solimp[2] > 0):
            raise ValueError(f"solimp must have 0 < dmin <= dmax < 1 and a positive width, "
                             f"got {self.solimp!r}")
        object.__setattr__(self, "solref", solref)
        object.__setattr__(self, "solimp", solimp)
        object.__setattr__(self, "timestep", float(self.timestep))
        object.__setattr__(self, "iterations", int(self.iterations))
        object.__setattr__(self, "ls_iterations", int(self.ls_iterations))
        object.__setattr__(self, "condim", int(self.condim))

    @property
    def solver_iterations(self) -> int:
        """The most solver iterations per step: :attr:`iterations`, as Physics names it."""
        return self.iterations

    def refined(self, factor: float, iterations: int | None = None,
                tolerance: float | None = None) -> MujocoPhysics:
        """The same model with a step ``factor`` times smaller (the audit's ladder).

        MuJoCo's contact ``solref`` and the servo gains are per second already, so only
        the step (and the solver settings, if given) change.

        Parameters
        ----------
        factor : float
            How many times finer the step is (> 0; 2 halves it).
        iterations, tolerance : optional
            New solver settings.
        """
        if not (is_real(factor) and factor > 0):
            raise ValueError(f"factor must be a number > 0, got {factor!r}")
        return replace(self, timestep=self.timestep / factor,
                       iterations=self.iterations if iterations is None else iterations,
                       tolerance=self.tolerance if tolerance is None else tolerance)

    def strict(self) -> MujocoPhysics:
        """The finest rung of the audit's ladder.

        Half the step, twice the iterations and a tolerance a hundred times smaller, as
        :meth:`qdmod.robots.physics.Physics.strict`.
        """
        return self.refined(2, 2 * self.iterations, self.tolerance / 100)

    @property
    def servo_kp(self) -> float:
        """The position actuator's stiffness (N m/rad): ``servo_gain * servo_kv``."""
        return self.servo_gain * self.servo_kv

    def config(self) -> dict[str, Any]:
        """Plain JSON-able settings (what ``config.json`` records); tuples as lists."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_config(cls, config: dict[str, Any] | None) -> MujocoPhysics:
        """The settings a run recorded (None: :data:`DEFAULT_MUJOCO_PHYSICS`).

        Raises
        ------
        ValueError
            On unknown keys or invalid values.
        """
        if config is None:
            return DEFAULT_MUJOCO_PHYSICS
        if not isinstance(config, dict):
            raise ValueError(f"MuJoCo settings must be a mapping, got {config!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise ValueError(f"unknown MuJoCo settings {unknown}; known: {sorted(known)}")
        return cls(**config)

    def describe(self) -> str:
        """One line: ``MuJoCo, step 1/240 s, implicitfast, Newton ...``."""
        hz = 1.0 / self.timestep
        step = f"1/{hz:.0f} s" if abs(hz - round(hz)) < 1e-6 else f"{self.timestep:g} s"
        cap = ("no speed cap" if self.velocity_cap is None
               else f"speed cap {self.velocity_cap:g} rad/s")
        return (f"MuJoCo, step {step}, {self.integrator}, {self.solver} "
                f"({self.iterations} iterations), {self.cone} friction "
                f"{self.friction:g} (condim {self.condim}"
                + (f", torsional {self.torsional_friction:g}" if self.condim >= 4 else "")
                + (f", rolling {self.rolling_friction:g}" if self.condim == 6 else "")
                + "), contact solref "
                f"{' '.join(f'{v:g}' for v in self.solref)} solimp "
                f"{' '.join(f'{v:g}' for v in self.solimp)}, servo kp {self.servo_kp:g} "
                f"kv {self.servo_kv:g} N m, {self.max_torque:g} N m, {cap}, armature "
                f"{self.armature:g} kg m^2")


#: qdmod's MuJoCo settings, chosen by the MuJoCo study (``benchmarks/results/mujoco-study``).
DEFAULT_MUJOCO_PHYSICS = MujocoPhysics()
