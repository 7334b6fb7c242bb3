"""The paper's benchmark as a qdmod Task: evolve modular robots that walk far."""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.checks import check_int, check_non_negative
from qdmod.descriptor_space import DescriptorSpace
from qdmod.evaluation.validate import validate_evaluations
from qdmod.individuals import FAILED
from qdmod.robots.encoding import MorphologyError, from_json, validate
from qdmod.robots.engines import MUJOCO, PYBULLET, check_engine, engine_of_task
from qdmod.robots.geometry import Realisation, realise
from qdmod.robots.morphology import MAX_DEPTH, MAX_MODULES, Morphology
from qdmod.robots.mujoco_physics import DEFAULT_MUJOCO_PHYSICS, MujocoPhysics
from qdmod.robots.operators import MorphologyRepresentation
from qdmod.robots.physics import DEFAULT_PHYSICS, LEGACY_PHYSICS, Physics, physics_of_task
from qdmod.robots.simulation import SimulationResult, World, simulate
from qdmod.robots.starts import (
    EVALUATION_STREAM,
    HEADING_JITTER,
    NOMINAL,
    START_JITTER,
    Start,
    jittered_starts,
)
from qdmod.robots.strategy_params import STRATEGY_PARAMS
from qdmod.robots.terrains import Terrain, make_terrain
from qdmod.task import AUDITABLE, REPLAYABLE, Evaluations, Task

if TYPE_CHECKING:
    from qdmod.robots.mujoco_world import MujocoWorld
    from qdmod.robots.rerun_view import RobotView


def module_count_space(max_modules: int = MAX_MODULES) -> DescriptorSpace:
    """The paper's repertoire: one cell per (Rect count, Servo count) pair.

    Rect counts 1..max_modules (the root is a Rect) by Servo counts 0..max_modules-1,
    so ``max_modules x max_modules`` cells, of which those with
    ``rects + servos <= max_modules`` are reachable (210 of 400 for 20 modules).
    """
    rects = np.arange(1, max_modules + 1)[:, None]
    servos = np.arange(max_modules)[None, :]
    return DescriptorSpace(
        names=("rect_modules", "servo_modules"),
        lower=(0.5, -0.5),
        upper=(max_modules + 0.5, max_modules - 0.5),
        resolution=(max_modules, max_modules),
        reachable=rects + servos <= max_modules,
        qd_offset=0.0,
    )


class Locomotion(Task):
    """Modular robots walking on a terrain, as in the paper.

    Genomes are :class:`~qdmod.robots.morphology.Morphology` trees varied by a
    :class:`~qdmod.robots.operators.MorphologyRepresentation`. Each evaluation builds
    the robot in this process's :class:`~qdmod.robots.simulation.World` (made on first
    use and kept for every later evaluation; never pickled), runs the controllers for
    ``warmup_seconds`` and then ``sim_seconds``, and scores the horizontal
    straight-line displacement of the root over the measured period. Descriptors are
    the realised (Rect, Servo) counts. Physics explosions and escapes come back with
    status "unstable" and no fitness.

    Parameters
    ----------
    terrain : {"flat", "wall", "ripple"}
    sim_seconds, warmup_seconds : float
        Measured and warm-up durations (s).
    physics : Physics, MujocoPhysics or dict, optional
        Simulator settings (time step, solver, self-collision), or their ``config()``
        dict: a :class:`~qdmod.robots.physics.Physics`
        (:data:`~qdmod.robots.physics.DEFAULT_PHYSICS` by default) for PyBullet, a
        :class:`~qdmod.robots.mujoco_physics.MujocoPhysics`
        (:data:`~qdmod.robots.mujoco_physics.DEFAULT_MUJOCO_PHYSICS` by default) for
        MuJoCo. Recorded in the run's config, so runs under different physics are
        never pooled.
    p_morph, p_ctrl, sigma, max_modules, max_depth
        The representation's parameters (see :class:`MorphologyRepresentation`); the
        paper's values per strategy are in :data:`qdmod.paper.PAPER_TASK_PARAMS`.
    terrain_params : dict, optional
        Dimensions overriding the terrain's defaults (see :mod:`qdmod.robots.terrains`).
    samples : int
        Simulations per evaluation. 1 (the paper's protocol): one simulation from the
        terrain's spawn pose. ``k > 1``: a robust fitness, the median over ``k`` starts
        (:func:`~qdmod.robots.starts.jittered_starts`: the nominal one and ``k - 1``
        moved by ``start_jitter`` and turned by up to ``heading_jitter``, drawn from
        the genome, so a replay reproduces them), with every sample, their minimum and
        maximum in the evaluation's info (``fitness_samples``, ``fitness_min``,
        ``fitness_max``) and so in the lineage. A robot unstable from any start is
        unstable. Workers split a batch by samples, so ``k`` samples on ``w`` workers
        cost about ``k / w`` robots' time per robot.
    start_jitter : float
        Distance (m) of a perturbed start from the spawn point.
    heading_jitter : float
        Largest turn (rad) of a perturbed start.
    start_stream : str
        Which sequence of starts (:func:`~qdmod.robots.starts.jittered_starts`): the
        evaluation's, whose first start is the nominal one, or another name (``qdmod
        reevaluate``'s), whose starts are all perturbed and shared with no other stream.
    engine : {"pybullet", "mujoco"}
        The physics engine (:mod:`qdmod.robots.engines`). PyBullet is the default and
        the paper's; MuJoCo (``pip install 'qdmod[mujoco]'``,
        :mod:`qdmod.robots.mujoco_world`) builds the same robots on the same terrains,
        with settings chosen by a study on evolved elites (``docs/robot-benchmark.md``,
        "A second engine: MuJoCo"); its fitness is not PyBullet's. A MuJoCo task's
        config records ``engine``, the MuJoCo version and every MuJoCo setting; a
        PyBullet task's config is what it was before the engine existed.
    """

    name = "locomotion"
    capabilities = frozenset({REPLAYABLE, AUDITABLE})
    strategy_params = STRATEGY_PARAMS
    fitness_unit = "m"
    fitness_description = "distance walked"
    representation: MorphologyRepresentation

    def __init__(
        self,
        terrain: str = "flat",
        sim_seconds: float = 20.0,
        warmup_seconds: float = 2.0,
        physics: Physics | MujocoPhysics | Mapping[str, Any] | None = None,
        *,
        p_morph: float = 0.2,
        p_ctrl: float = 1.0,
        sigma: float = 0.01,
        max_modules: int = MAX_MODULES,
        max_depth: int = MAX_DEPTH,
        terrain_params: dict[str, float] | None = None,
        samples: int = 1,
        start_jitter: float = START_JITTER,
        heading_jitter: float = HEADING_JITTER,
        start_stream: str = EVALUATION_STREAM,
        engine: str = PYBULLET,
    ) -> None:
        for label, value in (("sim_seconds", sim_seconds), ("warmup_seconds", warmup_seconds)):
            check_non_negative(f"{label} (seconds)", value)
        self.engine = check_engine(engine)
        settings: type[Physics] | type[MujocoPhysics] = (
            MujocoPhysics if engine == MUJOCO else Physics)
        if physics is None:
            physics = DEFAULT_MUJOCO_PHYSICS if engine == MUJOCO else DEFAULT_PHYSICS
        elif isinstance(physics, Mapping):
            try:
                physics = settings.from_config(dict(physics))
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"physics: {exc}") from None
        if not isinstance(physics, settings):
            raise TypeError(f"physics of engine {engine!r} must be a qdmod.robots."
                            f"{settings.__name__} or its config() dict, got {physics!r}")
        if engine == MUJOCO:
            from qdmod.robots.mujoco_physics import require_mujoco

            self.mujoco_version: str | None = require_mujoco().__version__
        else:
            self.mujoco_version = None
        if not isinstance(terrain, str | Terrain):
            raise TypeError(f"terrain must be a terrain name ('flat', 'wall' or 'ripple') "
                            f"or a Terrain, got {terrain!r}")
        if terrain_params is not None and not (
                isinstance(terrain_params, dict)
                and all(isinstance(k, str) for k in terrain_params)):
            raise TypeError(f"terrain_params must be a dict of parameter name to number, "
                            f"got {terrain_params!r}")
        self.samples = check_int("samples", samples, 1)
        self.start_jitter = check_non_negative("start_jitter (m)", start_jitter)
        self.heading_jitter = check_non_negative("heading_jitter (rad)", heading_jitter)
        if not isinstance(start_stream, str) or not start_stream:
            raise TypeError(f"start_stream must be a non-empty str, got {start_stream!r}")
        self.start_stream = start_stream
        self.terrain = terrain
        self.sim_seconds = float(sim_seconds)
        self.warmup_seconds = float(warmup_seconds)
        self.physics: Physics | MujocoPhysics = physics
        self.terrain_params = dict(terrain_params or {})
        self.representation = MorphologyRepresentation(
            p_morph=p_morph, p_ctrl=p_ctrl, sigma=sigma, max_modules=max_modules,
            max_depth=max_depth,
        )
        self.descriptor_space = module_count_space(max_modules)
        self._world: World | MujocoWorld | None = None
        # Fail now, not in a worker, on an unknown terrain or a bad parameter.
        make_terrain(terrain, **self.terrain_params)

    @property
    def timestep(self) -> float:
        """Physics step (s) of :attr:`physics`."""
        return self.physics.timestep

    @property
    def world(self) -> World | MujocoWorld:
        """The world of this process (built on first use, then kept).

        A :class:`~qdmod.robots.simulation.World` for PyBullet, a
        :class:`~qdmod.robots.mujoco_world.MujocoWorld` for MuJoCo.
        """
        if self._world is None:
            terrain = make_terrain(self.terrain, **self.terrain_params)
            if isinstance(self.physics, MujocoPhysics):
                from qdmod.robots.mujoco_world import MujocoWorld

                self._world = MujocoWorld(terrain, physics=self.physics)
            else:
                self._world = World(terrain, physics=self.physics)
        return self._world

    def simulate(self, genome: Morphology, record_every: int | None = None,
                 start: Start = NOMINAL) -> SimulationResult:
        """One simulation of ``genome`` from ``start`` (optionally recording link poses)."""
        world = self.world
        if isinstance(world, World):
            return simulate(world, genome, self.sim_seconds, self.warmup_seconds,
                            record_every=record_every, start=start)
        from qdmod.robots.mujoco_world import simulate as simulate_mujoco

        return simulate_mujoco(world, genome, self.sim_seconds, self.warmup_seconds,
                               record_every=record_every, start=start)

    def _simulate_in_mujoco(self, realisation: Realisation, start: Start) -> SimulationResult:
        """:meth:`simulate` of a realised genome in this MuJoCo task's world.

        The world reuses the model it compiled for this same realisation object last
        (:meth:`~qdmod.robots.mujoco_world.MujocoWorld.reused`), so the starts of a robust
        fitness share one compiled model.
        """
        from qdmod.robots.mujoco_world import MujocoWorld
        from qdmod.robots.mujoco_world import simulate as simulate_mujoco

        world = self.world
        assert isinstance(world, MujocoWorld)
        return simulate_mujoco(world, realisation, self.sim_seconds, self.warmup_seconds,
                               start=start)

    def starts(self, genome: Morphology) -> tuple[Start, ...]:
        """The :attr:`samples` starts an evaluation of ``genome`` simulates from."""
        return jittered_starts(genome, self.samples, self.start_jitter, self.heading_jitter,
                               self.start_stream)

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Simulates each genome in turn; unstable or invalid ones come back as such.

        A genome that is not a valid tree within the representation's ``max_modules``
        and ``max_depth`` (see :func:`~qdmod.robots.encoding.validate`: unknown module
        types, bad faces or rotations, missing, NaN or out-of-range controller values,
        shared or cyclic subtrees) is not simulated: its row is "failed", with the
        problem and its path as the error. With :attr:`samples` > 1 each genome is
        simulated from each of its :meth:`starts` and the samples are joined by
        :meth:`combine_samples`.
        """
        if self.samples == 1 and self.start_stream == EVALUATION_STREAM:
            return self._simulate_rows(genomes, np.zeros(len(genomes), dtype=np.int64))
        k = self.samples
        rows = np.empty(len(genomes) * k, dtype=object)
        rows[:] = [genome for genome in genomes for _ in range(k)]
        per_sample = self._simulate_rows(rows, np.tile(np.arange(k), len(genomes)))
        return self.combine_samples(genomes, validate_evaluations(per_sample, len(rows), 2))

    def evaluate_samples(self, genomes: np.ndarray, samples: np.ndarray) -> Evaluations:
        """Simulates sample ``samples[i]`` of ``genomes[i]``: from its start of that index."""
        return self._simulate_rows(genomes, np.asarray(samples, dtype=np.int64))

    def combine_samples(self, genomes: np.ndarray, per_sample: Evaluations) -> Evaluations:
        """Each genome's median fitness over its samples, with the samples as info.

        A genome failed in a sample (an invalid genome fails in all) is failed; one
        unstable from any start is unstable, the error naming the first such start.
        Info columns: ``fitness_samples`` ``(n, samples)`` (NaN where a sample is not
        "ok"), ``fitness_min`` and ``fitness_max`` ``(n,)``.
        """
        n, k = len(genomes), self.samples
        if len(per_sample) != n * k:
            raise ValueError(f"{len(per_sample)} sample rows for {n} genomes of {k} samples")
        values = np.asarray(per_sample.fitness, dtype=np.float64).reshape(n, k)
        status = np.asarray(per_sample.status, dtype=object).reshape(n, k)
        errors = np.asarray(per_sample.errors, dtype=object).reshape(n, k)
        descriptors = np.asarray(per_sample.descriptors, dtype=np.float64).reshape(n, k, -1)
        out_status = np.full(n, "ok", dtype=object)
        out_errors = np.full(n, None, dtype=object)
        fitness = np.full(n, np.nan)
        for i in range(n):
            bad = [j for j in range(k) if status[i, j] != "ok"]
            if bad:
                failed = [j for j in bad if status[i, j] == FAILED]
                j = (failed or bad)[0]
                out_status[i] = status[i, j]
                out_errors[i] = (errors[i, j] if status[i, j] == FAILED or k == 1 else
                                 f"from start {j} of {k}: {errors[i, j]}")
            else:
                fitness[i] = float(np.median(values[i]))
        finite = np.isfinite(values)
        some = finite.any(axis=1)
        low = np.where(some, np.where(finite, values, np.inf).min(axis=1), np.nan)
        high = np.where(some, np.where(finite, values, -np.inf).max(axis=1), np.nan)
        info = {"fitness_samples": values, "fitness_min": low, "fitness_max": high}
        return Evaluations(fitness, descriptors[:, 0].copy(), out_status, out_errors, info)

    def _simulate_rows(self, genomes: np.ndarray, samples: np.ndarray) -> Evaluations:
        """Row ``i``: genome ``i`` simulated from its start ``samples[i]``."""
        n = len(genomes)
        fitness = np.full(n, np.nan)
        descriptors = np.full((n, 2), np.nan)
        status = np.full(n, "ok", dtype=object)
        errors = np.full(n, None, dtype=object)
        # MuJoCo: consecutive rows of one genome (its starts) share one realisation,
        # hence one compiled model; PyBullet realises with its physics' own settings, and
        # a subclass with a simulate of its own (the surrogate) is left to it.
        shares = (isinstance(self.physics, MujocoPhysics)
                  and type(self).simulate is Locomotion.simulate)
        shared: tuple[Morphology, Realisation] | None = None
        for i, genome in enumerate(genomes):
            if not isinstance(genome, Morphology):
                status[i] = FAILED
                errors[i] = f"genome is a {type(genome).__name__}, not a Morphology"
                continue
            try:
                validate(genome, max_modules=self.representation.max_modules,
                         max_depth=self.representation.max_depth)
            except MorphologyError as error:
                status[i] = FAILED
                errors[i] = f"invalid genome: {error}"
                continue
            sample = int(samples[i])
            if not 0 <= sample < self.samples:
                raise ValueError(f"sample {sample} of a task with samples={self.samples}")
            nominal = sample == 0 and self.start_stream == EVALUATION_STREAM
            start = NOMINAL if nominal else self.starts(genome)[sample]
            if shares:
                if shared is None or shared[0] is not genome:
                    shared = (genome, realise(genome))
                result = self._simulate_in_mujoco(shared[1], start)
            else:
                result = self.simulate(genome, start=start)
            fitness[i] = result.fitness
            descriptors[i] = result.descriptors
            status[i] = result.status
            errors[i] = result.error
        return Evaluations(fitness, descriptors, status, errors)

    def genome_view(self, replay_fps: float = 30.0, terrain_view: float = 2.5,
                    **options: Any) -> RobotView:
        """The robot walking on its terrain, for the Rerun viewer.

        A :class:`~qdmod.robots.rerun_view.RobotView`; Rerun is imported only now.

        Parameters
        ----------
        replay_fps : float
            Recorded frames per simulated second of a replay.
        terrain_view : float
            Half side (m) of the square of terrain drawn around the start.
        **options
            Other viewer settings (ignored).
        """
        from qdmod.robots.rerun_view import RobotView

        return RobotView(self, replay_fps=replay_fps, terrain_view=terrain_view)

    def config(self) -> dict[str, Any]:
        """Parameters of this task (the representation's are saved separately).

        The physics is given as its ``config()`` dict. A MuJoCo task adds ``engine``
        ("mujoco") and ``mujoco_version``; a PyBullet task records no engine (its config
        is what it was before the MuJoCo engine existed).
        """
        config = {
            "name": self.name,
            "terrain": self.terrain,
            "terrain_params": self.terrain_params,
            "sim_seconds": self.sim_seconds,
            "warmup_seconds": self.warmup_seconds,
            "physics": self.physics.config(),
            "p_morph": self.representation.p_morph,
            "p_ctrl": self.representation.p_ctrl,
            "sigma": self.representation.sigma,
            "max_modules": self.representation.max_modules,
            "max_depth": self.representation.max_depth,
            "samples": self.samples,
            "start_jitter": self.start_jitter,
            "heading_jitter": self.heading_jitter,
            "start_stream": self.start_stream,
        }
        if self.engine != PYBULLET:
            config.update(engine=self.engine, mujoco_version=self.mujoco_version)
        return config

    @classmethod
    def recorded_physics(cls, config: Mapping[str, Any]) -> Physics | MujocoPhysics:
        """The physics settings a run of this task recorded in its task ``config``.

        A :class:`~qdmod.robots.Physics`, or a :class:`~qdmod.robots.MujocoPhysics` for
        a run on the MuJoCo engine; a qdmod 0.1 config (none recorded) gives
        :data:`~qdmod.robots.LEGACY_PHYSICS`.

        Raises
        ------
        TypeError, ValueError
            The recorded settings are not valid ones.
        """
        if engine_of_task(dict(config)) == MUJOCO:
            return MujocoPhysics.from_config(config.get("physics"))
        return physics_of_task(dict(config))

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> Locomotion:
        """The task a run recorded with :meth:`config`.

        A config without ``physics`` is from qdmod 0.1, which recorded only the time
        step: it gets :data:`~qdmod.robots.physics.LEGACY_PHYSICS` with that step. A
        config without ``engine`` is a PyBullet task. A MuJoCo task recorded under
        another MuJoCo version than the installed one is restored with a warning (its
        results may differ in the last bits).
        """
        params = {k: v for k, v in config.items() if k != "name"}
        engine = engine_of_task(params)
        if engine == MUJOCO:
            recorded = params.pop("mujoco_version", None)
            params["physics"] = MujocoPhysics.from_config(params.get("physics"))
            task = cls(params.pop("terrain", "flat"), **params)
            if recorded is not None and recorded != task.mujoco_version:
                warnings.warn(f"the task was recorded with MuJoCo {recorded}; MuJoCo "
                              f"{task.mujoco_version} is installed", stacklevel=2)
            return task
        params["physics"] = physics_of_task(params)
        params.pop("timestep", None)
        return cls(params.pop("terrain", "flat"), **params)

    def __getstate__(self) -> dict[str, Any]:
        """The state to pickle: all but the World, which each process builds for itself."""
        state = self.__dict__.copy()
        state["_world"] = None  # each process builds its own
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restores a pickled task; one pickled by qdmod 0.1 gets its legacy physics."""
        if "physics" not in state:  # pickled by qdmod 0.1: it simulated the legacy way
            timestep = state.pop("timestep", LEGACY_PHYSICS.timestep)
            state["physics"] = Physics.from_config(None, timestep)
        state.setdefault("engine", PYBULLET)  # pickled before the MuJoCo engine existed
        state.setdefault("mujoco_version", None)
        self.__dict__.update(state)

    def close(self) -> None:
        """Closes this process's World (a new one is made if the task is used again)."""
        if self._world is not None:
            self._world.close()
            self._world = None

    def __repr__(self) -> str:
        """The task as ``Locomotion(terrain=..., sim_seconds=..., warmup_seconds=...)``."""
        samples = f", samples={self.samples}" if self.samples > 1 else ""
        engine = f", engine={self.engine!r}" if self.engine != PYBULLET else ""
        return (f"Locomotion(terrain={self.terrain!r}, sim_seconds={self.sim_seconds}, "
                f"warmup_seconds={self.warmup_seconds}{samples}{engine})")


_WORLDS: dict[tuple[str, Physics], World] = {}


def evaluate(
    morphology: Morphology | str | dict[str, Any],
    terrain: str = "flat",
    sim_seconds: float = 20.0,
    warmup_seconds: float = 2.0,
    record_every: int | None = None,
    physics: Physics | None = None,
    **terrain_params: float,
) -> SimulationResult:
    """Evaluates one robot (a Morphology, its JSON text or its JSON dict).

    Worlds are kept per terrain configuration and physics in this process, so repeated
    calls cost only the simulation.
    """
    if isinstance(morphology, dict):
        morphology = json.dumps(morphology)
    if isinstance(morphology, str | bytes):
        morphology = from_json(morphology)
    if not isinstance(morphology, Morphology):
        raise MorphologyError(f"expected a Morphology or its JSON, got {type(morphology).__name__}")
    validate(morphology, max_modules=None, max_depth=None)
    physics = DEFAULT_PHYSICS if physics is None else physics
    key = (json.dumps([terrain, sorted(terrain_params.items())]), physics)
    if key not in _WORLDS:
        _WORLDS[key] = World(make_terrain(terrain, **terrain_params), physics=physics)
    return simulate(_WORLDS[key], morphology, sim_seconds, warmup_seconds,
                    record_every=record_every)
