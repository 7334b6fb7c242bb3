"""The task registry: names, aliases, entry points, parameters and configs round-tripping."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import qdmod
import qdmod.registry
from qdmod.tasks import available_tasks, from_config, make, register_task, registry, task_spec

from helpers import LineTask, registered_task

ROOT = Path(__file__).resolve().parents[2]
#: Every built-in task with parameters other than its defaults.
BUILT_IN = {
    "sphere": {"dim": 6, "resolution": 12, "sigma": 0.2},
    "arm": {"dof": 5, "resolution": 16, "sigma": 0.3},
    "locomotion": {"terrain": "ripple", "sim_seconds": 3.0, "warmup_seconds": 0.5,
                   "p_morph": 0.4, "sigma": 0.005, "max_modules": 12,
                   "terrain_params": {"spacing": 0.5}},
    "surrogate-locomotion": {"terrain": "wall", "sim_seconds": 8.0, "p_morph": 0.1},
}


def test_the_built_in_tasks_and_the_alias() -> None:
    known = available_tasks()
    assert set(BUILT_IN) <= set(known)
    assert known["surrogate-locomotion"] == ["surrogate"]
    assert type(make("surrogate")).__name__ == "SurrogateLocomotion"
    assert type(make("Surrogate_Locomotion")).__name__ == "SurrogateLocomotion"
    assert isinstance(make("sphere"), qdmod.tasks.Sphere)
    assert task_spec("arm").parameters() == ("dof", "resolution", "sigma")


@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_every_task_round_trips_through_its_config(name: str) -> None:
    task = make(name, **BUILT_IN[name])
    config = task.config()
    assert config["name"] == name
    for key, value in BUILT_IN[name].items():
        assert config[key] == value
    assert make(**config).config() == config
    assert from_config(config).config() == config
    assert type(from_config(config)) is type(task)


def test_registering_the_robot_tasks_imports_no_simulator() -> None:
    code = ("import sys, qdmod, qdmod.cli, qdmod.paper.plan; "
            "qdmod.tasks.available_tasks(); qdmod.tasks.task_spec('locomotion'); "
            "qdmod.cli.build_parser(); "
            "print(sorted(m for m in ('pybullet', 'qdmod.robots.locomotion', 'rerun') "
            "if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_an_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown task 'maze'; valid tasks: arm, .*"
                                         r"surrogate-locomotion \(surrogate\)"):
        make("maze")
    with pytest.raises(TypeError, match="task name must be a string"):
        make(3)


def test_unknown_missing_and_bad_parameters_are_named() -> None:
    with pytest.raises(TypeError, match=r"unknown parameter 'size' \(= 3\) of task 'sphere'; "
                                        r"its parameters: dim, resolution, sigma"):
        make("sphere", size=3)
    with pytest.raises(TypeError, match=r"unknown parameters 'a' \(= 1\), 'b' \(= 2\)"):
        make("arm", a=1, b=2)
    with pytest.raises(ValueError, match="dim must be an integer >= 2, got 1") as error:
        make("sphere", dim=1)
    assert "making task 'sphere'" in error.value.__notes__[0]
    with pytest.raises(TypeError, match="dof must be an integer"):
        make("arm", dof=2.5)

    def needs(width: int, height: int = 2) -> qdmod.Task:
        return qdmod.tasks.Sphere(dim=width * height)

    with registered_task("needy", needs), \
            pytest.raises(TypeError, match=r"task 'needy' needs the parameter 'width'"):
        make("needy")


def test_a_class_a_function_a_string_and_a_decorator() -> None:
    with registered_task("line", LineTask, aliases=("segment",)):
        assert isinstance(make("segment"), LineTask)
        assert from_config({"name": "line"}).config() == {"name": "line"}
        register_task("line", "helpers:LineTask")  # the same class by name: allowed
        with pytest.raises(ValueError, match="'line' is already registered"):
            register_task("line", lambda: LineTask())
    with registered_task("line", "helpers:LineTask") as spec:
        assert spec.load() is LineTask and isinstance(make("line"), LineTask)
    with registered_task("maze", lambda dof=3: qdmod.tasks.Arm(dof=dof)):
        task = from_config({"name": "maze", "dof": 4})  # a function: config minus name
        assert isinstance(task, qdmod.tasks.Arm) and task.dof == 4

    saved = registry.TASKS.snapshot()
    try:
        @register_task("line")
        class Line(LineTask):
            """A decorated task."""

        assert isinstance(make("line"), Line)
    finally:
        registry.TASKS.restore(saved)


def test_bad_registrations_are_errors_naming_the_problem() -> None:
    with pytest.raises(ValueError, match=r"records its runs as 'line'.*LineTask.name = 'walk'"):
        register_task("walk", LineTask)
    with pytest.raises(TypeError, match=r"not a subclass of qdmod\.Task"):
        register_task("dict", dict)
    with pytest.raises(ValueError, match="is not 'module:attribute'"):
        register_task("nowhere", "helpers.LineTask")
    with pytest.raises(TypeError, match="must be a Task class, a function"):
        register_task("number", 3)
    with pytest.raises(TypeError, match="aliases must be a tuple of names, got 'ring'"):
        register_task("line", LineTask, aliases="ring")
    with registered_task("ghost", "helpers:NoSuchTask"), \
            pytest.raises(ImportError, match="'helpers:NoSuchTask' does not exist"):
        make("ghost")
    with registered_task("wrong", "helpers:LineTask"), \
            pytest.raises(ValueError, match="records its runs as 'line'"):
        make("wrong")
    with registered_task("not-a-task", lambda: "a string"), \
            pytest.raises(TypeError, match=r"returned a str, not a qdmod\.Task"):
        make("not-a-task")
    for bad in ({"dim": 3}, ["sphere"], {"name": 1}):
        with pytest.raises(TypeError, match="task config must be a mapping with a 'name'"):
            from_config(bad)


def test_entry_points_are_registered_lazily(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "plugin_tasks.py").write_text(
        "import qdmod\n\n"
        "class Ring(qdmod.tasks.Sphere):\n"
        "    '''A plugin task.'''\n\n"
        "    name = 'ring'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    found = [importlib.metadata.EntryPoint("ring", "plugin_tasks:Ring", "qdmod.tasks")]
    calls = []

    def entry_points(group: str) -> list[importlib.metadata.EntryPoint]:
        calls.append(group)
        return found

    monkeypatch.setattr(qdmod.registry, "entry_points", entry_points)
    monkeypatch.setattr(registry.TASKS, "_entry_points_read", False)
    with registered_task("sphere", qdmod.tasks.Sphere):  # restores the registry after
        assert isinstance(make("sphere"), qdmod.tasks.Sphere)
        assert calls == []  # a known name reads no entry points
        assert "ring" in available_tasks() and calls == ["qdmod.tasks"]
        assert "plugin_tasks" not in sys.modules  # listed, not imported
        task = make("ring", dim=4)
        assert type(task).__name__ == "Ring" and "plugin_tasks" in sys.modules
        assert from_config(task.config()).config() == task.config()
    sys.modules.pop("plugin_tasks", None)


def test_the_entry_point_group_is_declared() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert registry.ENTRY_POINT_GROUP in project["entry-points"]
    assert "qdmod.strategies" in project["entry-points"]
