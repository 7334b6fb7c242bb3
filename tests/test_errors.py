"""qdmod's errors: one base, ``qdmod.QdmodError``, under every error qdmod defines, each
still the built-in type it always was, all exported from ``qdmod`` and ``qdmod.errors``."""

from __future__ import annotations

import pickle
import re
from pathlib import Path

import pytest

import qdmod
import qdmod.errors
from qdmod.checkpoint import CHECKPOINT_NAME, PREVIOUS_NAME, CheckpointError
from qdmod.lineage import LineageError, LineageStore
from qdmod.robots.encoding import MorphologyError, from_json

QDMOD_DIR = Path(qdmod.__file__).resolve().parent

#: Every error qdmod defines, with the built-in type it also is and the module it lives in.
ERRORS = [
    (CheckpointError, RuntimeError, "qdmod.checkpoint"),
    (LineageError, RuntimeError, "qdmod.lineage.store"),
    (MorphologyError, ValueError, "qdmod.robots.encoding"),
    (qdmod.RunLockedError, RuntimeError, "qdmod.run_lock"),
    (qdmod.MissingDependencyError, ImportError, "qdmod.errors"),
    (qdmod.ClusterLostError, RuntimeError, "qdmod.errors"),
    (qdmod.UntrustedCheckpointError, RuntimeError, "qdmod.checkpoint"),
    (qdmod.StateError, ValueError, "qdmod.safe_state"),
    (qdmod.UntrustedStateError, ValueError, "qdmod.safe_state"),
]


@pytest.mark.parametrize(("error", "builtin", "module"), ERRORS,
                         ids=[e.__name__ for e, _, _ in ERRORS])
def test_each_error_is_a_qdmod_error_and_still_its_builtin_type(
        error: type[Exception], builtin: type[Exception], module: str) -> None:
    assert issubclass(error, qdmod.QdmodError) and issubclass(error, builtin)
    assert error.__module__ == module  # kept where it was defined
    assert getattr(qdmod, error.__name__) is error
    assert getattr(qdmod.errors, error.__name__) is error
    assert error.__name__ in qdmod.__all__ and error.__name__ in qdmod.errors.__all__
    instance = error("something is wrong")
    with pytest.raises(builtin):  # `except RuntimeError` / `except ValueError` still work
        raise instance
    copy = pickle.loads(pickle.dumps(instance))  # crosses process boundaries intact
    assert type(copy) is error and str(copy) == "something is wrong"


def test_qdmod_error_is_exported_and_an_exception() -> None:
    assert qdmod.QdmodError is qdmod.errors.QdmodError
    assert issubclass(qdmod.QdmodError, Exception)
    assert "QdmodError" in qdmod.__all__
    assert {"QdmodError", "CheckpointError", "LineageError", "MorphologyError",
            "MissingDependencyError"} <= set(dir(qdmod.errors))
    with pytest.raises(AttributeError, match="no attribute 'NoSuchError'"):
        _ = qdmod.errors.NoSuchError


def test_every_error_class_in_qdmod_derives_from_qdmod_error() -> None:
    """Every exception class defined anywhere in qdmod/ (found by reading the source)."""
    defined = re.compile(r"^\s*class (\w+)\(([^)]*)\):", re.M)
    found = {}
    for path in sorted(QDMOD_DIR.rglob("*.py")):
        for name, bases in defined.findall(path.read_text()):
            if name.startswith("_"):  # private control flow, caught where it is raised
                continue
            if re.search(r"Error|Exception", bases) or name.endswith("Error"):
                found[name] = path
    assert set(found) >= {"QdmodError", "CheckpointError", "LineageError",
                          "MorphologyError", "MissingDependencyError"}
    for name, path in found.items():
        assert issubclass(getattr(qdmod, name), qdmod.QdmodError), f"{name} in {path}"
        assert name in qdmod.__all__, f"{name} ({path}) is not exported from qdmod"


def test_qdmod_error_catches_a_corrupt_checkpoint(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    opt = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                          run_dir=run_dir, checkpoint_every=1, lineage=False,
                          strategy_params={"init_size": 4, "batch_size": 4, "elitism": 1})
    opt.run(8)
    opt.close()
    (run_dir / CHECKPOINT_NAME).write_bytes(b"PK\x03\x04 not a checkpoint")
    (run_dir / PREVIOUS_NAME).unlink()
    with pytest.raises(qdmod.QdmodError, match=r"checkpoint\.npz is corrupt") as info:
        qdmod.Optimizer.resume(run_dir)
    assert type(info.value) is CheckpointError


def test_qdmod_error_catches_a_broken_genome() -> None:
    with pytest.raises(qdmod.QdmodError, match="malformed morphology JSON") as info:
        from_json('{"format": "qdmod.morphology", "version": 1, "root": ')
    assert type(info.value) is MorphologyError
    document = ('{"format": "qdmod.morphology", "version": 1, "root": {"type": "servo", '
                '"rotation": 0, "children": {}}}')
    with pytest.raises(qdmod.QdmodError, match="root must be a 'rect' module") as info:
        from_json(document)  # a servo cannot be the root
    assert type(info.value) is MorphologyError


def test_qdmod_error_catches_a_lineage_error(tmp_path: Path) -> None:
    not_a_store = tmp_path / "lineage.sqlite"
    not_a_store.write_bytes(b"this is not an SQLite database, not even close" * 20)
    with pytest.raises(qdmod.QdmodError, match="lineage store") as info:
        LineageStore(not_a_store, readonly=True)
    assert type(info.value) is LineageError
    with pytest.raises(qdmod.QdmodError, match="no lineage store"):
        LineageStore(tmp_path / "nowhere.sqlite", readonly=True)


def test_the_command_line_reports_qdmod_errors_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from qdmod.cli import main

    (tmp_path / CHECKPOINT_NAME).write_bytes(b"garbage")
    assert main(["resume", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("qdmod: error: ") and "corrupt" in err and err.count("\n") == 1
