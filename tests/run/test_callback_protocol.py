"""The Callback protocol that run persistence uses: the Optimizer names no callback.

The lineage recorder and the checkpointer are ordinary callbacks: their order, their
config entries, their checkpoint state and their cleanup come from the protocol, so a
third-party callback with a ``state_key`` is saved and rebuilt by resume as they are.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qdmod
from qdmod.callbacks import Callback, in_order, resumable_callback
from qdmod.individuals import Individuals

QDMOD_DIR = Path(qdmod.__file__).resolve().parent


def test_the_optimizer_module_names_neither_the_recorder_nor_the_checkpointer() -> None:
    tree = ast.parse((QDMOD_DIR / "optimizer.py").read_text())
    names = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    names |= {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)}
    imported = {alias.name for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and not _type_checking_only(tree, node)
                for alias in node.names}
    assert "Checkpointer" not in names | imported
    assert "LineageRecorder" not in imported  # only as a type, under TYPE_CHECKING
    assert not [node for node in ast.walk(tree) if isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name) and node.func.id == "isinstance"]


def _type_checking_only(tree: ast.Module, target: ast.ImportFrom) -> bool:
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) \
                and node.test.id == "TYPE_CHECKING" and target in node.body:
            return True
    return False


class Counter(Callback):
    """A third-party callback that keeps a count across checkpoints."""

    state_key = "test-counter"
    order = 50

    def __init__(self, seen: int = 0) -> None:
        self.seen = seen
        self.closed = False

    def on_batch(self, optimizer: Any, batch: Individuals, metrics: dict[str, Any]) -> None:
        self.seen += len(batch)

    def state(self, run_dir: Path | None = None) -> dict[str, Any]:
        return {"seen": self.seen}

    @classmethod
    def from_state(cls, state: dict[str, Any], batches: int,
                   run_dir: Path | None = None) -> Counter:
        cls.check_state(state)
        return cls(int(state["seen"]))

    @staticmethod
    def check_state(state: dict[str, Any]) -> None:
        if not isinstance(state.get("seen"), int | np.integer):
            raise ValueError(f"its counter's 'seen' must be an int, got {state.get('seen')!r}")

    def on_close(self, optimizer: Any) -> None:
        self.closed = True


def test_a_callback_with_a_state_key_is_registered_and_ordered() -> None:
    assert resumable_callback("test-counter") is Counter
    assert resumable_callback("lineage") is qdmod.LineageRecorder
    assert resumable_callback("checkpointer") is qdmod.Checkpointer
    with pytest.raises(ValueError, match="unknown callback 'nope'"):
        resumable_callback("nope")
    plain, counter = Callback(), Counter()
    recorder, checkpointer = qdmod.LineageRecorder(), qdmod.Checkpointer(2)
    assert in_order([plain, counter, checkpointer, recorder]) == [
        recorder, checkpointer, counter, plain]


def test_a_third_party_resumable_callback_is_saved_and_rebuilt(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    counter = Counter()
    params = {"init_size": 8, "batch_size": 8, "elitism": 1}
    opt = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=3,
                          run_dir=run_dir, checkpoint_every=1, callbacks=[counter],
                          strategy_params=params)
    opt.run(24)
    assert [type(c).__name__ for c in opt.callbacks] == [
        "LineageRecorder", "Checkpointer", "Counter"]
    assert opt.config["checkpoint_every"] == 1 and opt.config["lineage"] == {
        "path": None, "genomes": False}
    opt.close()
    assert counter.closed and counter.seen == 24
    resumed = qdmod.Optimizer.resume(run_dir)
    rebuilt = [c for c in resumed.callbacks if isinstance(c, Counter)]
    assert len(rebuilt) == 1 and rebuilt[0] is not counter and rebuilt[0].seen == 24
    resumed.run(40)
    assert rebuilt[0].seen == 40
    resumed.close()
    with pytest.raises(ValueError, match="do not pass them"):
        qdmod.Optimizer.resume(run_dir, callbacks=[Counter()])


def test_a_run_without_persistence_has_the_absent_config_entries() -> None:
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                          lineage=False)
    assert opt.callbacks == [] and opt.lineage is None
    assert opt.config["checkpoint_every"] is None and opt.config["lineage"] is None
    opt.close()


def test_the_strategy_fits_its_default_initial_population_to_a_small_budget() -> None:
    opt = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                          lineage=False)
    default = opt.strategy.init_size
    with pytest.warns(UserWarning, match=f"default initial population of {default}"):
        opt.run(5)
    strategy: Any = opt.strategy
    assert strategy.init_size == 5 and strategy.elitism <= 5 and opt.evaluations == 5
    opt.close()
    chosen = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                             lineage=False, strategy_params={"init_size": 20})
    with pytest.raises(ValueError, match="smaller than ga's initial population"):
        chosen.run(5)
    chosen.close()
