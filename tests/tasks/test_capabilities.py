"""Tasks say what qdmod's tools can do with their runs; no tool tests a task's name."""

from __future__ import annotations

import ast
import json
from pathlib import Path
from typing import Any, ClassVar

import pytest

import qdmod
from qdmod.cli import main, task_from_args
from qdmod.task import AUDITABLE, REPLAYABLE
from qdmod.tasks import register_task, task_capabilities, task_spec
from qdmod.tasks.registry import TASKS

QDMOD_DIR = Path(qdmod.__file__).resolve().parent


def test_the_robot_tasks_declare_their_capabilities() -> None:
    assert task_capabilities("locomotion") == {REPLAYABLE, AUDITABLE}
    assert task_capabilities({"name": "surrogate-locomotion"}) == {REPLAYABLE}
    assert task_capabilities("sphere") == frozenset()
    assert task_capabilities({"name": "no-such-task"}) == frozenset()  # says "cannot"
    assert task_capabilities({}) == frozenset()


def test_no_tool_tests_a_task_by_its_name() -> None:
    """Outside the registry and the paper suite, "locomotion" is only the task's name."""
    allowed = {"tasks/__init__.py", "robots/locomotion.py", "paper/task_params.py",
               "paper/ablation_report.py"}
    found = []
    for path in sorted(QDMOD_DIR.rglob("*.py")):
        where = path.relative_to(QDMOD_DIR).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and node.value == "locomotion" \
                    and where not in allowed:
                found.append(f"{where}:{node.lineno}")
    assert not found, found


class Walker(qdmod.tasks.Sphere):
    """A plugin task that declares a capability and per-strategy defaults."""

    name = "test-walker"
    capabilities: ClassVar[frozenset[str]] = frozenset({REPLAYABLE})
    strategy_params: ClassVar[dict[str, dict[str, Any]]] = {"ga": {"sigma": 0.25}}

    def config(self) -> dict[str, Any]:
        return {**super().config(), "name": self.name}


@pytest.fixture
def walker() -> Any:
    register_task("test-walker", Walker)
    yield Walker
    TASKS.unregister("test-walker")


def test_a_plugin_task_declares_capabilities_and_strategy_defaults(walker: Any) -> None:
    assert task_spec("test-walker").capabilities == {REPLAYABLE}
    assert task_spec("test-walker").strategy_defaults("sofo") == {"sigma": 0.25}
    assert task_spec("test-walker").strategy_defaults("map-elites") == {}
    from qdmod.cli import build_parser

    args = build_parser().parse_args(["run", "--task", "test-walker", "--strategy", "ga",
                                      "--out", "unused"])
    task = task_from_args(args)
    assert isinstance(task, Walker) and task.sigma == 0.25


def test_replay_refuses_a_run_of_a_task_that_is_not_replayable(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = tmp_path / "sphere"
    assert main(["run", "--task", "sphere", "--dim", "2", "--evaluations", "20",
                 "--init-size", "10", "--batch-size", "10", "--out", str(run_dir)]) == 0
    assert json.loads((run_dir / "config.json").read_text())["task"]["name"] == "sphere"
    capsys.readouterr()
    assert main(["replay", str(run_dir)]) == 1
    err = capsys.readouterr().err
    assert "whose individuals cannot be replayed" in err and "'sphere'" in err
