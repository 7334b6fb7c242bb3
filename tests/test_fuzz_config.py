"""Fuzzing wrong types and values in the configuration of runs, tasks and resumes.

Every bad argument of ``qdmod.Optimizer``, the tasks and ``Optimizer.resume`` must be
a ``ValueError`` or ``TypeError`` (or qdmod's ``CheckpointError``) raised by qdmod's
own code at the boundary, naming the parameter, never an error from inside numpy,
pyribs, pymoo or DEAP; and a failed construction leaves nothing behind (no run
directory, no temporary lineage directory, no worker process, checkpoint files as they
were).
"""

from __future__ import annotations

import io
import math
import multiprocessing
import os
import pickle
import re
import tempfile
import warnings
from collections.abc import Callable
from decimal import Decimal
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import qdmod
from qdmod.run.checkpoint_format import CHECKPOINT_NAME, PREVIOUS_NAME, CheckpointError
from qdmod.state_encoding import encode, read_state_file, write_state_file

FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
               HealthCheck.function_scoped_fixture])

QDMOD_DIR = Path(qdmod.__file__).resolve().parent


def raised_at_the_boundary(call: Callable[[], Any], parameter: str,
                           errors: tuple[type[BaseException], ...] = (ValueError, TypeError)
                           ) -> BaseException:
    """Calls ``call``; asserts it raises one of ``errors`` from qdmod's own code, naming
    the parameter (``parameter``, a regular expression) in its message. Returns it."""
    with pytest.raises(errors) as info:
        call()
    error = info.value
    assert not isinstance(error, LookupError | AttributeError | RecursionError)
    last = Path(info.traceback[-1].path).resolve()
    assert QDMOD_DIR in last.parents, f"raised inside {last}, not in qdmod: {error!r}"
    assert re.search(parameter, str(error)), f"{parameter!r} not named in: {error}"
    return error


# --------------------------------------------------------------------------- bad values

nans = st.sampled_from([math.nan, math.inf, -math.inf, np.float64("nan")])
not_numbers = st.one_of(st.none(), st.text(max_size=4), st.just([1]), st.just({"a": 1}),
                        st.just(b"1"), st.just(1j), st.just(object()))
bools = st.sampled_from([True, False, np.True_])

#: Never an integer >= 1 (fractional and integral floats, bools, text, NaN ...).
not_positive_ints = st.one_of(st.integers(max_value=0), st.floats(allow_nan=True), nans,
                              bools, not_numbers, st.just("10"), st.just(np.float64(3.0)))
not_non_negative_ints = st.one_of(st.integers(max_value=-1), st.floats().filter(
    lambda v: v != int(v) if math.isfinite(v) else True), nans, st.just(2.0), bools,
    not_numbers)
#: Never a probability in [0, 1].
not_probabilities = st.one_of(st.floats().filter(lambda v: not 0 <= v <= 1), nans,
                              st.integers().filter(lambda v: not 0 <= v <= 1),
                              bools, not_numbers, st.just("0.5"))
not_finite_numbers = st.one_of(nans, bools, not_numbers, st.just("1.0"))
not_non_negative_numbers = st.one_of(st.floats(max_value=-1e-300), st.integers(max_value=-1),
                                     not_finite_numbers)

STRATEGY_PARAMETERS: dict[str, dict[str, st.SearchStrategy]] = {
    "map-elites": {
        "batch_size": not_positive_ints,
        "init_size": not_positive_ints,
        "selection": st.one_of(st.text(max_size=8).filter(
            lambda s: s not in ("curiosity", "uniform")), not_numbers, bools, st.integers()),
        "tournament_size": not_positive_ints,
        "p_crossover": not_probabilities,
        "curiosity_reward": not_finite_numbers,
        "curiosity_penalty": not_finite_numbers,
    },
    "nsga2": {
        "batch_size": not_positive_ints,
        "init_size": not_positive_ints,
        "p_crossover": not_probabilities,
        "eliminate_duplicates": st.one_of(st.integers(), st.floats(), not_numbers),
    },
    "ga": {
        "batch_size": not_positive_ints,
        "init_size": not_positive_ints,
        "tournament_size": not_positive_ints,
        "elitism": st.one_of(st.integers(max_value=-1), st.integers(min_value=201),
                             st.floats(), nans, bools, not_numbers),
        "p_crossover": not_probabilities,
    },
}


@st.composite
def bad_strategy_params(draw: st.DrawFn) -> tuple[str, str, Any]:
    """(strategy, parameter, bad value), one parameter wrong, the rest default."""
    strategy = draw(st.sampled_from(sorted(STRATEGY_PARAMETERS)))
    name = draw(st.sampled_from(sorted(STRATEGY_PARAMETERS[strategy])))
    return strategy, name, draw(STRATEGY_PARAMETERS[strategy][name])


def lineage_temp_dirs() -> set[str]:
    """The temporary lineage directories Optimizers without a run_dir made so far."""
    return {p for p in os.listdir(tempfile.gettempdir()) if p.startswith("qdmod-run-")}


def assert_nothing_left(run_dir: Path, before: set[str]) -> None:
    assert not run_dir.exists(), f"{run_dir} was created by a failed construction"
    assert lineage_temp_dirs() == before, "a failed construction left a lineage directory"
    assert multiprocessing.active_children() == []


SPHERE = qdmod.tasks.Sphere(dim=2, resolution=4)


@FUZZ
@given(bad_strategy_params(), st.booleans())
def test_a_bad_strategy_parameter_is_a_clear_error_naming_it(
        case: tuple[str, str, Any], with_run_dir: bool) -> None:
    strategy, name, value = case
    before = lineage_temp_dirs()
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        raised_at_the_boundary(lambda: qdmod.Optimizer(
            strategy, SPHERE, seed=0, strategy_params={name: value},
            run_dir=run_dir if with_run_dir else None, workers=2), name)
        assert_nothing_left(run_dir, before)
    # The strategy's own constructor defers to the same checks at setup.
    cls = qdmod.strategies.strategy_class(strategy)
    raised_at_the_boundary(lambda: qdmod.Optimizer(cls(**{name: value}), SPHERE), name)


@FUZZ
@given(st.sampled_from(["strategy", "seed", "workers", "strategy_params", "callbacks",
                        "run_dir", "lineage", "lineage_genomes", "checkpoint_every",
                        "initial_genomes", "task"]), st.data())
def test_a_bad_optimizer_argument_is_a_clear_error_naming_it(name: str,
                                                             data: st.DataObject) -> None:
    bad: dict[str, st.SearchStrategy] = {
        "strategy": st.one_of(st.text(max_size=10).filter(
            lambda s: s.strip().lower().replace("_", "-") not in _known_strategies()),
            st.integers(), st.none(), st.just(["ga"]), st.just(qdmod.strategies.GA)),
        "seed": st.one_of(st.integers(max_value=-1), st.floats(), nans, bools,
                          st.just("1"), st.just([1]), st.just(np.float64(1.0))),
        "workers": not_positive_ints,
        "strategy_params": st.one_of(st.lists(st.integers(), max_size=2), st.text(max_size=3),
                                     st.integers(), st.just({1: 2}),
                                     st.just({"no_such_parameter": 1})),
        "callbacks": st.one_of(st.integers(), st.text(min_size=1, max_size=3),
                               st.just([object()]), st.just([None]), st.just([1, 2]),
                               st.just(qdmod.Callback())),
        "run_dir": st.one_of(st.integers(), st.floats(), st.just([]), st.just(b"x")),
        "lineage": st.one_of(st.integers(), st.floats(), st.none(), st.just([])),
        "lineage_genomes": st.one_of(st.integers(), st.text(max_size=3), st.just([])),
        "checkpoint_every": not_positive_ints.filter(lambda v: v is not None),
        "initial_genomes": st.one_of(
            st.integers(), st.just("12"), st.just(b"12"), st.just({"a": 1}), st.just([]),
            st.just([[1.0, 2.0, 3.0]]), st.just([["a", "b"]]), st.just([[1.0], [1.0, 2.0]]),
            st.just(np.zeros((3, 5))), st.just(np.zeros(2))),
        "task": st.one_of(st.none(), st.text(max_size=5), st.just(qdmod.tasks.Sphere)),
    }
    value = data.draw(bad[name])
    before = lineage_temp_dirs()
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        kwargs: dict[str, Any] = {"seed": 1, "run_dir": run_dir, "workers": 2,
                                  name: value}
        task = kwargs.pop("task", SPHERE)
        strategy = kwargs.pop("strategy", "map-elites")
        named = {"strategy_params": r"strategy_params|'no_such_parameter'"}.get(name, name)
        raised_at_the_boundary(lambda: qdmod.Optimizer(strategy, task, **kwargs), named)
        assert_nothing_left(run_dir, before)


def _known_strategies() -> set[str]:
    known = qdmod.strategies.available_strategies()
    return set(known) | {alias for aliases in known.values() for alias in aliases}


def test_checkpoint_every_without_a_run_dir_leaves_nothing_behind() -> None:
    before = lineage_temp_dirs()
    raised_at_the_boundary(lambda: qdmod.Optimizer("ga", SPHERE, checkpoint_every=2),
                           "checkpoint_every")
    assert lineage_temp_dirs() == before


# --------------------------------------------------------------------------- tasks

LOCOMOTION_PARAMETERS: dict[str, st.SearchStrategy] = {
    "terrain": st.one_of(st.text(max_size=8).filter(
        lambda s: s not in ("flat", "wall", "ripple")), st.integers(), st.none(),
        st.just(["flat"])),
    "sim_seconds": not_non_negative_numbers,
    "warmup_seconds": not_non_negative_numbers,
    "physics": st.one_of(st.integers(), st.text(max_size=5), st.floats(),
                         st.just({"solver_iterationz": 50}), st.just({"solver_iterations": "x"}),
                         st.just(["module-pairs"])),
    "p_morph": not_probabilities,
    "p_ctrl": not_probabilities,
    "sigma": not_non_negative_numbers,
    "max_modules": not_positive_ints,
    "max_depth": not_non_negative_ints,
    "terrain_params": st.one_of(
        st.lists(st.integers(), max_size=2), st.text(min_size=1, max_size=3), st.integers(),
        st.just({1: 2.0}),
        st.dictionaries(st.sampled_from(["extent", "no_such_dimension"]),
                        st.one_of(not_non_negative_numbers, st.floats(-1e6, -1e-3)),
                        min_size=1, max_size=1)),
}


@FUZZ
@given(st.sampled_from(sorted(LOCOMOTION_PARAMETERS)), st.data())
def test_a_bad_locomotion_parameter_is_a_clear_error_naming_it(name: str,
                                                               data: st.DataObject) -> None:
    value = data.draw(LOCOMOTION_PARAMETERS[name])
    expected = name
    if name == "terrain_params" and isinstance(value, dict) and value:
        expected = next(iter(value)) if isinstance(next(iter(value)), str) else name
    elif name == "terrain" and isinstance(value, str):
        expected = "terrain"
    kwargs = {name: value}
    raised_at_the_boundary(lambda: qdmod.robots.Locomotion(**kwargs), expected)


PHYSICS_PARAMETERS: dict[str, st.SearchStrategy] = {
    "timestep": st.one_of(st.floats(max_value=0.0), st.floats(min_value=0.1000001),
                          not_finite_numbers, st.just(0)),
    "solver_iterations": not_positive_ints,
    "residual_threshold": st.one_of(st.floats(max_value=-1e-300), nans, not_finite_numbers,
                                    st.just(math.inf)),
    "cone_friction": st.one_of(st.integers(), st.none(), st.text(max_size=3)),
    "friction_anchors": st.one_of(st.integers(), st.none(), st.text(max_size=3)),
    "rolling_friction": st.one_of(st.floats(max_value=-1e-300), nans, not_finite_numbers,
                                  st.just(math.inf)),
    "contact_erp": not_probabilities,
    "friction_erp": not_probabilities,
    "joint_erp": not_probabilities,
    "servo_gain": st.one_of(st.floats(max_value=0.0), nans, bools, st.text(max_size=3),
                            st.just(math.inf)),
    "max_penetration": st.one_of(st.floats(max_value=-1e-300), nans, bools,
                                 st.text(max_size=3), st.just(math.inf)),
    "self_collision": st.one_of(st.text(max_size=8), st.none(), st.integers()),
}


@FUZZ
@given(st.sampled_from(sorted(PHYSICS_PARAMETERS)), st.data())
def test_a_bad_physics_setting_is_a_clear_error_naming_it(name: str,
                                                          data: st.DataObject) -> None:
    value = data.draw(PHYSICS_PARAMETERS[name])
    raised_at_the_boundary(lambda: qdmod.robots.Physics(**{name: value}), name)
    config = {**qdmod.robots.DEFAULT_PHYSICS.config(), name: value}
    raised_at_the_boundary(lambda: qdmod.robots.Physics.from_config(config), name)


def test_recorded_physics_settings_with_unknown_keys_are_refused() -> None:
    config = {**qdmod.robots.DEFAULT_PHYSICS.config(), "gravity": -9.81}
    raised_at_the_boundary(lambda: qdmod.robots.Physics.from_config(config), "gravity")
    raised_at_the_boundary(lambda: qdmod.robots.Physics.from_config([1]), "mapping")


SPHERE_LIKE: dict[str, dict[str, st.SearchStrategy]] = {
    "sphere": {"dim": st.one_of(st.integers(max_value=1), not_positive_ints),
               "resolution": not_positive_ints, "sigma": not_non_negative_numbers},
    "arm": {"dof": not_positive_ints, "resolution": not_positive_ints,
            "sigma": not_non_negative_numbers},
}


@FUZZ
@given(st.sampled_from(["sphere", "arm"]), st.data())
def test_a_bad_sphere_or_arm_parameter_is_a_clear_error_naming_it(
        task: str, data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(sorted(SPHERE_LIKE[task])))
    value = data.draw(SPHERE_LIKE[task][name])
    cls = {"sphere": qdmod.tasks.Sphere, "arm": qdmod.tasks.Arm}[task]
    raised_at_the_boundary(lambda: cls(**{name: value}), name)


def test_valid_numpy_and_integral_values_are_still_accepted() -> None:
    task = qdmod.tasks.Sphere(dim=np.int64(3), resolution=np.int32(5), sigma=np.float32(0.5))
    assert (task.dim, task.resolution, task.sigma) == (3, 5, 0.5)
    robot = qdmod.robots.Locomotion(
        sim_seconds=np.float64(0.5), warmup_seconds=0, max_modules=np.int64(5),
        physics=qdmod.robots.Physics(timestep=np.float32(0.01),
                                     solver_iterations=np.int64(30)))
    assert robot.representation.max_modules == 5
    assert robot.physics.solver_iterations == 30 and type(robot.timestep) is float
    opt = qdmod.Optimizer(qdmod.strategies.GA(init_size=4, batch_size=4, elitism=1), task,
                          seed=np.uint32(3), workers=np.int64(1), lineage=False)
    assert opt.run(8).metrics["evaluations"].iloc[-1] == 8


# --------------------------------------------------------------------------- integers

#: Anything but an integer: floats (integral ones such as 2.0 included), bools, numpy
#: floats and bools, fractions, decimals, text, None, containers.
not_integers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), bools,
                         st.sampled_from([2.0, np.float64(3.0), np.float32(1.0), np.bool_(False),
                                          Fraction(3, 1), Decimal(4), "3", b"3", None, [1],
                                          (2,), 1j]))


def _strategy(name: str, **params: Any) -> Callable[[], Any]:
    cls = qdmod.strategies.strategy_class(name)
    return lambda: cls(**params).setup(SPHERE, np.random.SeedSequence(0))


def _rerun_logger(**params: Any) -> Any:
    from qdmod.viewer import RerunLogger

    return RerunLogger(save=Path(tempfile.gettempdir()) / "qdmod-never-written.rrd", **params)


def _frames(**params: Any) -> Any:
    from qdmod.robots.examples import two_servo_walker
    from qdmod.robots.replay import render_frames

    return render_frames(two_servo_walker(), sim_seconds=0.0, warmup_seconds=0.0, **params)


def _world(**params: Any) -> Any:
    from qdmod.robots.simulation import World

    return World(**params)


def _env(**params: Any) -> Any:
    from qdmod.robots.env import ModularRobotEnv

    return ModularRobotEnv(**params)


def _ripple(**params: Any) -> Any:
    from qdmod.robots.terrains import make_terrain

    return make_terrain("ripple", **params)


def _representation(**params: Any) -> Any:
    from qdmod.robots.operators import MorphologyRepresentation

    return MorphologyRepresentation(**params)


#: Every integer parameter outside qdmod/optimizer.py: (what, parameter as the message
#: names it, a call taking the value, minimum, maximum or None).
INTEGER_PARAMETERS: list[tuple[str, str, Callable[[Any], Any], int, int | None]] = [
    *[(f"{s}.{p}", p, lambda v, s=s, p=p: _strategy(s, **{p: v})(), 1, None)
      for s in ("map-elites", "ga", "nsga2") for p in ("batch_size", "init_size")],
    *[(f"{s}.tournament_size", "tournament_size",
       lambda v, s=s: _strategy(s, tournament_size=v)(), 1, None) for s in ("map-elites", "ga")],
    ("ga.elitism", "elitism", lambda v: _strategy("ga", elitism=v)(), 0, None),
    ("Sphere.dim", "dim", lambda v: qdmod.tasks.Sphere(dim=v), 2, None),
    ("Sphere.resolution", "resolution", lambda v: qdmod.tasks.Sphere(resolution=v), 1, None),
    ("Arm.dof", "dof", lambda v: qdmod.tasks.Arm(dof=v), 1, None),
    ("Arm.resolution", "resolution", lambda v: qdmod.tasks.Arm(resolution=v), 1, None),
    ("GaussianVector.dim", "dim", lambda v: qdmod.representations.GaussianVector(v), 1, None),
    ("Evaluator.workers", "workers",
     lambda v: qdmod.evaluation.Evaluator(SPHERE, workers=v), 1, None),
    ("Evaluator.chunks_per_worker", "chunks_per_worker",
     lambda v: qdmod.evaluation.Evaluator(SPHERE, chunks_per_worker=v), 1, None),
    ("DescriptorSpace.resolution", r"resolution\[1\]",
     lambda v: qdmod.DescriptorSpace(("x", "y"), (0, 0), (1, 1), (3, v)), 1, None),
    ("ProgressBar.total", "total", lambda v: qdmod.ProgressBar(total=v), 0, None),
    ("RerunLogger.max_lineage_nodes", "max_lineage_nodes",
     lambda v: _rerun_logger(max_lineage_nodes=v), 1, None),
    ("RerunLogger.port", "port", lambda v: _rerun_logger(port=v), 1, 65535),
    ("MorphologyRepresentation.max_modules", "max_modules",
     lambda v: _representation(max_modules=v), 1, None),
    ("MorphologyRepresentation.max_depth", "max_depth",
     lambda v: _representation(max_depth=v), 0, None),
    ("Locomotion.max_modules", "max_modules",
     lambda v: qdmod.robots.Locomotion(max_modules=v), 1, None),
    ("Locomotion.max_depth", "max_depth",
     lambda v: qdmod.robots.Locomotion(max_depth=v), 0, None),
    ("Physics.solver_iterations", "solver_iterations",
     lambda v: qdmod.robots.Physics(solver_iterations=v), 1, None),
    ("RippleTerrain.rings", "rings", lambda v: _ripple(rings=v), 1, None),
    ("World.rebuild_every", "rebuild_every", lambda v: _world(rebuild_every=v), 1, None),
    ("ModularRobotEnv.frame_skip", "frame_skip", lambda v: _env(frame_skip=v), 1, None),
    ("ModularRobotEnv.max_joints", "max_joints", lambda v: _env(max_joints=v), 1, None),
    ("ModularRobotEnv.width", "width", lambda v: _env(width=v), 1, None),
    ("ModularRobotEnv.height", "height", lambda v: _env(height=v), 1, None),
    ("render_frames.fps", "fps", lambda v: _frames(fps=v), 1, 240),
]


#: Integer parameters for which None is a valid value (no limit, or a size worked out).
NONE_ALLOWED = {"ProgressBar.total", "ModularRobotEnv.max_joints"}
EACH = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.parametrize("case", INTEGER_PARAMETERS, ids=[c[0] for c in INTEGER_PARAMETERS])
@EACH
@given(value=not_integers)
def test_a_non_integer_for_an_integer_is_a_type_error_naming_it(
        case: tuple[str, str, Callable[[Any], Any], int, int | None], value: Any) -> None:
    """qdmod's one rule (qdmod.checks.check_int): not an integer, bools and 2.0 included,
    is a TypeError; the message names the parameter."""
    what, parameter, call, _, _ = case
    assume(not (value is None and what in NONE_ALLOWED))
    error = raised_at_the_boundary(lambda: call(value), parameter, errors=(TypeError,))
    assert "integer" in str(error), (what, str(error))


@pytest.mark.parametrize("case", INTEGER_PARAMETERS, ids=[c[0] for c in INTEGER_PARAMETERS])
@EACH
@given(data=st.data())
def test_an_integer_out_of_range_is_a_value_error_naming_it(
        case: tuple[str, str, Callable[[Any], Any], int, int | None],
        data: st.DataObject) -> None:
    _, parameter, call, minimum, maximum = case
    below = st.integers(max_value=minimum - 1)
    above = st.nothing() if maximum is None else st.integers(min_value=maximum + 1)
    numpy_below = st.integers(-2**63, minimum - 1).map(np.int64)
    value = data.draw(st.one_of(below, above, numpy_below))
    raised_at_the_boundary(lambda: call(value), parameter, errors=(ValueError,))


@pytest.fixture(scope="module")
def small_store(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The lineage store of a small run."""
    run_dir = tmp_path_factory.mktemp("store") / "run"
    opt = qdmod.Optimizer("ga", SPHERE, seed=1, run_dir=run_dir,
                          strategy_params={"init_size": 4, "batch_size": 4, "elitism": 1})
    opt.run(12)
    opt.close()
    store = qdmod.lineage.LineageStore(run_dir / "lineage.sqlite")
    yield store
    store.close()


@pytest.mark.parametrize("value", [1.0, True, np.True_, "1", None, np.float64(2.0)])
@pytest.mark.parametrize("method, parameter", [
    ("individual", "id_"), ("ancestry", "id_"), ("population_at", "evaluation"),
    ("truncate", "batches"),
])
def test_lineage_queries_take_integers_only(small_store: Any, method: str, parameter: str,
                                            value: Any) -> None:
    batches = len(small_store.events())
    raised_at_the_boundary(lambda: getattr(small_store, method)(value), parameter,
                           errors=(TypeError,))
    assert len(small_store.events()) == batches  # truncate removed nothing
    if method == "population_at" and value is not None:  # None: the end of the run
        from qdmod.analysis import population_ancestry

        raised_at_the_boundary(lambda: population_ancestry(small_store, SPHERE.descriptor_space,
                                                           evaluation=value), parameter,
                               errors=(TypeError,))


def test_lineage_queries_still_take_numpy_integers(small_store: Any) -> None:
    first = small_store.individual(np.int64(0))
    assert first["id"] == 0
    assert len(small_store.population_at(np.int32(12))) == 4
    assert small_store.ancestry(np.uint8(5))["id"].iloc[0] == 5


@pytest.mark.filterwarnings("ignore:evaluations=1 is smaller")
@pytest.mark.parametrize("call, parameter", [
    (lambda: qdmod.Optimizer("ga", SPHERE, lineage=False).run(True), "evaluations"),
    (lambda: qdmod.Optimizer("ga", SPHERE, lineage=False).run(2000.0), "evaluations"),
    (lambda: qdmod.Optimizer("ga", SPHERE, seed=1.0, lineage=False), "seed"),
    (lambda: qdmod.Optimizer("ga", SPHERE, workers=True, lineage=False), "workers"),
    (lambda: qdmod.Optimizer("ga", SPHERE, run_dir=tempfile.mkdtemp(), lineage=False,
                             checkpoint_every=2.0), "checkpoint_every"),
])
def test_the_optimizer_follows_the_integer_rule(call: Callable[[], Any],
                                                parameter: str) -> None:
    try:
        call()
    except TypeError as exc:
        assert parameter in str(exc)
        return
    except ValueError:
        pass
    raise AssertionError(f"{parameter}: not a TypeError")


# --------------------------------------------------------------------------- resume


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """A small run with checkpoints; returns its directory and its checkpoint's state."""
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2, resolution=5), seed=2,
                          run_dir=run_dir, checkpoint_every=1,
                          strategy_params={"init_size": 8, "batch_size": 8})
    opt.run(24)
    opt.close()
    return run_dir, read_state_file(run_dir / CHECKPOINT_NAME)


def copy_run(source: Path, target: Path) -> Path:
    """The run directory's files (lineage, checkpoints) copied to ``target``."""
    target.mkdir(parents=True)
    for path in source.iterdir():
        (target / path.name).write_bytes(path.read_bytes())
    return target


#: Values a checkpoint can hold (data), of every kind but the right one.
junk = st.one_of(st.none(), st.booleans(), st.integers(-3, 3), st.floats(allow_nan=True),
                 st.text(max_size=4), st.lists(st.integers(), max_size=2),
                 st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
                 st.just(np.arange(3)), st.just((1, "a")))


def as_file(state: Any) -> bytes:
    """``state`` as the bytes of a checkpoint file (JSON and arrays)."""
    buffer = io.BytesIO()
    write_state_file(buffer, state)
    return buffer.getvalue()


@st.composite
def garbage_checkpoints(draw: st.DrawFn, state: dict[str, Any]) -> tuple[bytes, str]:
    """The bytes of a bad checkpoint.npz, and what its error must mention."""
    kind = draw(st.sampled_from(["bytes", "truncated", "flipped", "pickle", "not a dict",
                                 "format", "version", "missing", "wrong type", "wrong type",
                                 "wrong type"]))
    if kind == "bytes":
        return draw(st.binary(max_size=64)), "corrupt"
    good = as_file(state)
    if kind == "truncated":
        return good[:draw(st.integers(0, len(good) - 1))], "corrupt"
    if kind == "flipped":
        at = draw(st.integers(0, len(good) - 1))
        flipped = good[:at] + bytes([good[at] ^ draw(st.integers(1, 255))]) + good[at + 1:]
        if _decodes_to(flipped, state):  # a byte no reader uses (a zip header's date)
            return good[:len(good) // 2], "corrupt"
        return flipped, "corrupt"
    if kind == "pickle":
        return pickle.dumps({"format": "qdmod.checkpoint", "version": 2}), "is a pickle"
    if kind == "not a dict":
        return as_file(draw(junk)), "not a qdmod checkpoint"
    changed = dict(state)
    if kind == "format":
        changed["format"] = draw(junk)
        return as_file(changed), "not a qdmod checkpoint"
    if kind == "version":
        changed["version"] = draw(junk.filter(lambda v: not isinstance(v, int) or v not in
                                              (1, 2, 3)))
        return as_file(changed), "version"
    key = draw(st.sampled_from(["strategy", "task", "seed", "seed_sequence", "next_id",
                                "evaluations", "batches", "metrics", "callbacks",
                                "initial_genomes", "budget", "elapsed"]))
    if kind == "missing":
        del changed[key]
    else:
        changed[key] = draw(junk.filter(lambda v: not _fits(key, v)))
    return as_file(changed), key


def _decodes_to(payload: bytes, state: dict[str, Any]) -> bool:
    """Whether ``payload`` reads as a checkpoint holding exactly ``state``."""
    try:
        read = read_state_file(io.BytesIO(payload))
    except (qdmod.StateError, OSError):
        return False
    (doc, arrays), (want_doc, want_arrays) = encode(read), encode(state)
    return doc == want_doc and arrays.keys() == want_arrays.keys() and all(
        a.dtype == want_arrays[k].dtype and a.tobytes() == want_arrays[k].tobytes()
        for k, a in arrays.items())


def _fits(key: str, value: Any) -> bool:
    """Whether ``value`` has the right type for checkpoint entry ``key`` (then resume
    legitimately succeeds)."""
    if isinstance(value, bool | np.ndarray | tuple):  # never an entry's type
        return False
    if key in ("seed", "next_id", "evaluations", "batches", "initial_genomes"):
        return isinstance(value, int) and value >= 0
    if key == "budget":
        return value is None or (isinstance(value, int) and value >= 1)
    if key == "elapsed":
        return isinstance(value, int | float)
    if key == "callbacks":
        return value == {}  # a run without lineage or checkpointer
    if key == "metrics":
        return isinstance(value, list) and all(isinstance(v, dict) for v in value)
    return False


@FEW
@given(st.data())
def test_resuming_from_a_garbage_checkpoint_is_a_checkpoint_error_and_changes_nothing(
        finished_run: tuple[Path, dict[str, Any]], data: st.DataObject) -> None:
    source, state = finished_run
    payload, mentioned = data.draw(garbage_checkpoints(state))
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = copy_run(source, Path(tmp) / "run")
        (run_dir / PREVIOUS_NAME).unlink()  # nothing to fall back on
        (run_dir / CHECKPOINT_NAME).write_bytes(payload)
        files = {p.name: p.read_bytes() for p in run_dir.iterdir()}
        error = raised_at_the_boundary(lambda: qdmod.Optimizer.resume(run_dir),
                                       re.escape(CHECKPOINT_NAME), errors=(CheckpointError,))
        assert re.search(mentioned, str(error)), str(error)
        assert "\n" not in str(error)
        # Nothing was truncated, rewritten or added.
        assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == files


@FEW
@given(st.data())
def test_a_garbage_latest_checkpoint_falls_back_to_the_previous_one(
        finished_run: tuple[Path, dict[str, Any]], data: st.DataObject) -> None:
    source, state = finished_run
    payload, _ = data.draw(garbage_checkpoints(state))
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = copy_run(source, Path(tmp) / "run")
        (run_dir / CHECKPOINT_NAME).write_bytes(payload)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                opt = qdmod.Optimizer.resume(run_dir)
            except qdmod.UntrustedCheckpointError:
                # a pickle is never read, so there is nothing to fall back from
                assert payload.startswith(b"\x80")
                return
        assert any(CHECKPOINT_NAME in str(w.message) for w in caught)
        assert opt.evaluations == read_state_file(run_dir / PREVIOUS_NAME)["evaluations"] == 24
        opt.close()


@pytest.mark.parametrize("kwargs, parameter", [
    ({"run_dir": 5}, "run_dir"), ({"run_dir": None}, "run_dir"),
    ({"workers": 0}, "workers"), ({"workers": "2"}, "workers"), ({"workers": True}, "workers"),
    ({"callbacks": 3}, "callbacks"), ({"callbacks": [object()]}, "callbacks"),
])
def test_bad_resume_arguments_are_clear_errors_and_change_nothing(
        finished_run: tuple[Path, dict[str, Any]], tmp_path: Path, kwargs: dict[str, Any],
        parameter: str) -> None:
    run_dir = copy_run(finished_run[0], tmp_path / "run")
    files = {p.name: p.read_bytes() for p in run_dir.iterdir()}
    arguments = {"run_dir": run_dir, **kwargs}
    raised_at_the_boundary(lambda: qdmod.Optimizer.resume(**arguments), parameter)
    assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == files
