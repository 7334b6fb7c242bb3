"""The one small registry strategies, tasks and terrains share (``qdmod.registry``)."""

from __future__ import annotations

import importlib.metadata
import sys
from pathlib import Path
from typing import Any

import pytest

import qdmod.registry
from qdmod.registry import Registry, entry_point_path, load_entry_point
from qdmod.robots.terrains import TERRAINS
from qdmod.strategies.registry import STRATEGIES
from qdmod.tasks.registry import TASKS


@pytest.fixture
def plugin_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A module ``plugin_things`` on the path, not yet imported."""
    (tmp_path / "plugin_things.py").write_text("class Thing:\n    pass\n\n"
                                                "class Other:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "plugin_things"
    sys.modules.pop("plugin_things", None)


def test_names_are_normalised_once_and_aliases_resolve() -> None:
    registry: Registry[Any] = Registry("gadget")
    thing = object()
    assert registry.register(" Big_Thing ", thing, ("bt", "BIG")) == "big-thing"
    assert registry.load("BIG-THING") is registry.load("bt") is registry["big"] is thing
    assert registry.names() == {"big-thing": ["bt", "big"]}
    assert "Big_Thing" in registry and "small" not in registry
    with pytest.raises(ValueError, match=r"unknown gadget 'small'; valid gadgets: "
                                         r"big-thing \(bt, big\)"):
        registry.load("small")
    with pytest.raises(ValueError, match="a gadget named 'bt' is already registered"):
        registry.register("other", object(), ("bt",))
    with pytest.raises(TypeError, match="aliases must be a tuple"):
        registry.register("x", thing, "x")  # type: ignore[arg-type]


def test_a_text_entry_is_imported_only_when_loaded(plugin_module: str) -> None:
    registry: Registry[Any] = Registry("gadget")
    registry.register("thing", f"{plugin_module}:Thing")
    assert plugin_module not in sys.modules
    assert registry.entry("thing") == "plugin_things:Thing"
    loaded = registry.load("thing")
    assert loaded.__name__ == "Thing" and plugin_module in sys.modules
    assert registry.entry("thing") is loaded  # kept, not imported again
    registry.register("thing", "plugin_things:Thing")  # the same thing by name: allowed
    assert registry.entry("thing") is loaded
    with pytest.raises(ValueError, match="already registered"):
        registry.register("thing", "plugin_things:Other")
    assert entry_point_path(loaded) == "plugin_things:Thing"
    with pytest.raises(ImportError, match="does not exist"):
        load_entry_point("plugin_things:Missing")
    with pytest.raises(ValueError, match="is not 'module:attribute'"):
        load_entry_point("plugin_things")


def test_the_entry_point_group_is_read_only_for_an_unknown_name(
        plugin_module: str, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def entry_points(group: str) -> list[importlib.metadata.EntryPoint]:
        calls.append(group)
        return [importlib.metadata.EntryPoint("thing", "plugin_things:Thing", group)]

    monkeypatch.setattr(qdmod.registry, "entry_points", entry_points)
    registry: Registry[Any] = Registry("gadget", "test.gadgets")
    registry.register("own", object())
    registry.load("own")
    assert calls == []
    assert registry.load("thing").__name__ == "Thing" and calls == ["test.gadgets"]
    registry.names()
    assert calls == ["test.gadgets"]  # read once


def test_adopt_checks_what_is_registered_and_snapshots_restore() -> None:
    def adopt(name: str, obj: Any) -> Any:
        if not isinstance(obj, int):
            raise TypeError(f"{obj!r} is not an int")
        return obj * 10

    registry: Registry[int] = Registry("number", adopt=adopt)
    registry.register("one", 1)
    assert registry.load("one") == 10
    with pytest.raises(TypeError, match="is not an int"):
        registry.register("two", 2.5)  # type: ignore[arg-type]
    assert "two" not in registry
    saved = registry.snapshot()
    registry.register("three", 3)
    registry.restore(saved)
    assert "three" not in registry and "one" in registry
    registry.unregister("one")
    assert "one" not in registry


def test_strategies_tasks_and_terrains_share_it() -> None:
    for registry in (STRATEGIES, TASKS, TERRAINS):
        assert isinstance(registry, Registry)
    assert STRATEGIES.group == "qdmod.strategies" and TASKS.group == "qdmod.tasks"
    assert TERRAINS.group == "qdmod.terrains"
    assert set(TERRAINS.names()) >= {"flat", "wall", "ripple"}
    assert TERRAINS["Ripple"].kind == "ripple"  # normalised like every other name
    assert STRATEGIES.key("SOFO") == "ga" and TASKS.key("surrogate") == "surrogate-locomotion"
