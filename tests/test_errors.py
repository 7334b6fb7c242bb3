"""qdmod's errors: one base, ``qdmod.QdmodError``, under every error qdmod defines, each
still the built-in type it always was, all exported from ``qdmod`` and ``qdmod.errors``."""

from __future__ import annotations

import ast
import importlib
import pickle
import re
import subprocess
import sys
from pathlib import Path

import pytest

import qdmod
import qdmod.errors
from qdmod.lineage import LineageError, LineageStore
from qdmod.robots.encoding import MorphologyError, from_json
from qdmod.run.checkpoint_format import CHECKPOINT_NAME, PREVIOUS_NAME, CheckpointError

QDMOD_DIR = Path(qdmod.__file__).resolve().parent

#: Every error qdmod defines, the built-in types it also is, and where it was importable
#: from before it moved into qdmod.errors (still importable from there).
ERRORS = [
    (qdmod.CheckpointError, (RuntimeError,), "qdmod.run.checkpoint_format"),
    (qdmod.UntrustedCheckpointError, (RuntimeError,), "qdmod.run.checkpoint_format"),
    (qdmod.LineageError, (RuntimeError,), "qdmod.lineage"),
    (qdmod.LineageExistsError, (RuntimeError, FileExistsError), None),
    (qdmod.UnknownIndividualError, (KeyError,), None),
    (qdmod.MorphologyError, (ValueError,), "qdmod.robots.encoding"),
    (qdmod.RunLockedError, (RuntimeError,), "qdmod.run.lock"),
    (qdmod.RunFolderError, (ValueError,), "qdmod.run.files"),
    (qdmod.MissingRunFolderError, (ValueError, FileNotFoundError), None),
    (qdmod.StateError, (ValueError,), "qdmod.safe_state"),
    (qdmod.UntrustedStateError, (ValueError,), "qdmod.safe_state"),
    (qdmod.UnknownTaskError, (KeyError,), None),
    (qdmod.CallOrderError, (RuntimeError,), None),
    (qdmod.StrategyError, (RuntimeError,), None),
    (qdmod.SimulatorError, (RuntimeError,), None),
    (qdmod.WorkerStartError, (RuntimeError,), None),
    (qdmod.MissingDependencyError, (ImportError,), None),
    (qdmod.ClusterLostError, (RuntimeError,), None),
    (qdmod.ClusterUnreachableError, (ConnectionError,), None),
    (qdmod.ViewerError, (RuntimeError,), None),
    (qdmod.NoDisplayError, (RuntimeError,), "qdmod.viewer.view"),
]


@pytest.mark.parametrize(("error", "builtins", "old_home"), ERRORS,
                         ids=[e.__name__ for e, _, _ in ERRORS])
def test_each_error_is_a_qdmod_error_and_still_its_builtin_type(
        error: type[Exception], builtins: tuple[type[Exception], ...],
        old_home: str | None) -> None:
    assert issubclass(error, qdmod.QdmodError)
    assert error.__module__ == "qdmod.errors"  # every error on the ground floor
    assert getattr(qdmod, error.__name__) is error
    assert getattr(qdmod.errors, error.__name__) is error
    assert error.__name__ in qdmod.__all__ and error.__name__ in qdmod.errors.__all__
    if old_home is not None:  # re-exported where it has always been importable
        assert getattr(importlib.import_module(old_home), error.__name__) is error
    instance = error("something is wrong")
    for builtin in builtins:  # `except RuntimeError` / `except KeyError` still work
        with pytest.raises(builtin):
            raise instance
    assert str(instance) == "something is wrong"  # a KeyError's message is not quoted
    copy = pickle.loads(pickle.dumps(instance))  # crosses process boundaries intact
    assert type(copy) is error and str(copy) == "something is wrong"


def test_the_errors_module_imports_nothing_from_qdmod() -> None:
    tree = ast.parse((QDMOD_DIR / "errors.py").read_text())
    imported = [node.module or "" for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom)]
    imported += [alias.name for node in ast.walk(tree) if isinstance(node, ast.Import)
                 for alias in node.names]
    assert imported and not [m for m in imported if m.split(".")[0] == "qdmod"]
    code = ("import sys, importlib.util; spec = importlib.util.spec_from_file_location("
            f"'errors_alone', {str(QDMOD_DIR / 'errors.py')!r}); "
            "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m); "
            "print(sorted(k for k in sys.modules if k.split('.')[0] == 'qdmod'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


#: Built-in raises that stay built-in, each for its reason: an OS error passed on with
#: its errno (the lock file cannot be made), pyribs' own error for an empty archive.
BUILTIN_RAISES_KEPT = {("run/lock.py", "OSError"), ("strategies/archive_reads.py",
                                                     "IndexError")}


def test_no_qdmod_module_raises_a_builtin_error_for_a_non_argument_problem() -> None:
    """Argument checks raise ValueError/TypeError; everything else is a qdmod error."""
    builtin = {"RuntimeError", "KeyError", "LookupError", "IndexError", "OSError",
               "FileNotFoundError", "FileExistsError", "NotADirectoryError",
               "IsADirectoryError", "PermissionError", "ConnectionError", "Exception"}
    found = set()
    for path in sorted(QDMOD_DIR.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                raised = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(raised, ast.Name) and raised.id in builtin:
                    found.add((path.relative_to(QDMOD_DIR).as_posix(), raised.id))
    assert found <= BUILTIN_RAISES_KEPT, sorted(found - BUILTIN_RAISES_KEPT)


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
        assert path == QDMOD_DIR / "errors.py", f"{name} is defined in {path}"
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


def test_ask_and_tell_out_of_order_are_call_order_errors() -> None:
    opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                          lineage=False)
    with pytest.raises(qdmod.CallOrderError, match="without a pending batch"):
        opt.tell([0.0], [[0.0, 0.0]])
    opt.ask()
    with pytest.raises(qdmod.CallOrderError, match="ask\\(\\) called twice") as info:
        opt.ask()
    assert isinstance(info.value, RuntimeError)  # what callers caught before
    opt.close()


def test_a_missing_run_folder_and_an_unknown_individual_are_qdmod_errors(
        tmp_path: Path) -> None:
    from qdmod.analysis import load_run

    with pytest.raises(qdmod.MissingRunFolderError, match="no run directory") as missing:
        load_run(tmp_path / "nowhere")
    assert isinstance(missing.value, FileNotFoundError)
    run_dir = tmp_path / "run"
    opt = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                          run_dir=run_dir, strategy_params={"init_size": 4,
                                                            "batch_size": 4, "elitism": 1})
    opt.run(8)
    opt.close()
    store = LineageStore(run_dir / "lineage.sqlite", readonly=True)
    with pytest.raises(qdmod.UnknownIndividualError, match=r"^individual 99 is not in"):
        store.individual(99)
    store.close()


def test_the_command_line_reports_problems_and_keeps_the_traceback_of_a_bug(
        tmp_path: Path) -> None:
    import errno

    from qdmod.cli import reported_as_error

    assert reported_as_error(qdmod.CallOrderError("x"))
    assert reported_as_error(ValueError("--evaluations must be positive"))
    assert reported_as_error(FileNotFoundError(errno.ENOENT, "No such file",
                                               str(tmp_path)))
    assert reported_as_error(OSError(errno.ENOSPC, "No space left on device"))
    assert reported_as_error(ConnectionResetError(errno.ECONNRESET, "reset"))
    assert not reported_as_error(ZeroDivisionError("division by zero"))
    assert not reported_as_error(AttributeError("'NoneType' object has no attribute"))
    assert not reported_as_error(RuntimeError("an invariant broke"))  # a bug: traceback
    assert not reported_as_error(KeyError(3))


def test_every_error_crosses_a_dask_process_boundary() -> None:
    """Dask installs tblib's exception pickling (each error rebuilt by its ``__new__``),
    under which an error that is also an OSError must put the OSError first."""
    pytest.importorskip("tblib")
    code = (
        "import pickle, qdmod, qdmod.errors\n"
        "from tblib import pickling_support\n"
        "pickling_support.install()\n"
        "for name in qdmod.errors.__all__:\n"
        "    cls = getattr(qdmod.errors, name)\n"
        "    if not isinstance(cls, type) or not issubclass(cls, BaseException):\n"
        "        continue\n"
        "    try:\n"
        "        raise cls('something is wrong')\n"
        "    except cls as exc:\n"
        "        copy = pickle.loads(pickle.dumps(exc))\n"
        "        assert type(copy) is cls and str(copy) == 'something is wrong', name\n"
        "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
