"""The physics engines the robot benchmark runs on, by name.

``"pybullet"`` (:mod:`qdmod.robots.simulation`) is the default and the paper suite's
engine; ``"mujoco"`` (:mod:`qdmod.robots.mujoco_world`, the ``qdmod[mujoco]`` extra) is
the second one. A task config without ``engine`` is a PyBullet run (every run recorded
before the MuJoCo engine existed).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, TypeAlias

from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS, MujocoPhysics
from qdmod.robots.physics import DEFAULT_PHYSICS, Physics, physics_of_task
from qdmod.robots.starts import NOMINAL, Start

if TYPE_CHECKING:
    from qdmod.robots.geometry import Realisation
    from qdmod.robots.morphology import Morphology
    from qdmod.robots.mujoco_world import MujocoWorld
    from qdmod.robots.simulation import SimulationResult, World

#: The settings of either engine: PyBullet's :class:`~qdmod.robots.physics.Physics` or
#: MuJoCo's :class:`~qdmod.robots.mujoco_physics.MujocoPhysics` (never equal, so the
#: results of the two are never pooled).
EngineSettings: TypeAlias = Physics | MujocoPhysics

#: The default engine, the paper's.
PYBULLET = "pybullet"
#: DeepMind's MuJoCo (``pip install 'qdmod[mujoco]'``).
MUJOCO = "mujoco"
#: Every engine, the default first.
ENGINES = (PYBULLET, MUJOCO)


def check_engine(engine: Any) -> str:
    """``engine`` if it names an engine of :data:`ENGINES`, else a ValueError naming them."""
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; valid engines: {', '.join(ENGINES)}")
    return engine


def engine_of_task(task_config: Mapping[str, Any]) -> str:
    """The engine a locomotion task's config records (no ``engine``: PyBullet)."""
    return check_engine(task_config.get("engine", PYBULLET))


def engine_of_settings(settings: EngineSettings) -> str:
    """The engine whose settings ``settings`` are."""
    if isinstance(settings, MujocoPhysics):
        return MUJOCO
    if isinstance(settings, Physics):
        return PYBULLET
    raise TypeError(f"not the settings of an engine: {settings!r}")


def settings_of_task(task_config: Mapping[str, Any]) -> EngineSettings:
    """The engine settings a locomotion task's config records, for either engine.

    A PyBullet config without ``physics`` is from qdmod 0.1
    (:func:`~qdmod.robots.physics.physics_of_task`); a MuJoCo config without it means
    :data:`~qdmod.robots.mujoco_physics.DEFAULT_MUJOCO_PHYSICS`.

    Raises
    ------
    ValueError
        An unknown engine, or settings the engine does not know.
    """
    if engine_of_task(task_config) == MUJOCO:
        return MujocoPhysics.from_config(task_config.get("physics"))
    return physics_of_task(dict(task_config))


def default_settings(engine: str) -> EngineSettings:
    """The default settings of ``engine``."""
    return DEFAULT_MUJOCO_PHYSICS if check_engine(engine) == MUJOCO else DEFAULT_PHYSICS


def other_engine(engine: str) -> str:
    """The engine that is not ``engine`` (of the two)."""
    return MUJOCO if check_engine(engine) == PYBULLET else PYBULLET


def make_world(settings: EngineSettings, terrain: str = "flat",
               terrain_params: Mapping[str, float] | None = None) -> World | MujocoWorld:
    """A world of the engine of ``settings`` on ``terrain`` (MuJoCo imported only now)."""
    from qdmod.robots.terrains import make_terrain

    built = make_terrain(terrain, **dict(terrain_params or {}))
    if engine_of_settings(settings) == MUJOCO:
        from qdmod.robots.mujoco_world import MujocoWorld

        assert isinstance(settings, MujocoPhysics)
        return MujocoWorld(built, physics=settings)
    from qdmod.robots.simulation import World

    assert isinstance(settings, Physics)
    return World(built, physics=settings)


def simulate_in(world: World | MujocoWorld, robot: Morphology | Realisation,
                sim_seconds: float = 20.0, warmup_seconds: float = 2.0,
                on_step: Callable[[Any, int], None] | None = None,
                start: Start = NOMINAL) -> SimulationResult:
    """One evaluation in ``world``, of whichever engine: that engine's ``simulate``."""
    if getattr(world, "engine", PYBULLET) == MUJOCO:
        from qdmod.robots.mujoco_world import simulate as simulate_mujoco

        return simulate_mujoco(world, robot, sim_seconds, warmup_seconds,  # type: ignore[arg-type]
                               on_step=on_step, start=start)
    from qdmod.robots.simulation import simulate

    return simulate(world, robot, sim_seconds, warmup_seconds,  # type: ignore[arg-type]
                    on_step=on_step, start=start)


def realise_for(robot: Morphology, settings: EngineSettings) -> Realisation:
    """The body ``settings`` build for ``robot``.

    PyBullet's settings may shorten the servos
    (:attr:`~qdmod.robots.physics.Physics.servo_base_length`).
    """
    from qdmod.robots.geometry import realise

    return realise(robot, servo_base_length=getattr(settings, "servo_base_length", None))
