"""The Makefile installs only into the virtual environment it created.

``make docs VENV=path`` with a virtual environment made elsewhere (here: a folder whose
``bin/python`` and ``bin/mkdocs`` are scripts that log how they are called) runs its
tools as they are and never calls its ``pip``; ``make clean`` leaves it; a new ``VENV`` is
created, marked and installed into as before (``make -n``: what would run).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="no make")


def make(*args: str, dry: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "--no-print-directory", "-C", str(ROOT),
                           *(["-n"] if dry else []), *args],
                          capture_output=True, text=True, timeout=120)


def foreign_venv(root: Path, tools: tuple[str, ...]) -> tuple[Path, Path]:
    """A virtual environment not made by the Makefile, whose tools log their calls."""
    venv, log = root / "venv", root / "calls.log"
    (venv / "bin").mkdir(parents=True)
    for tool in tools:
        script = venv / "bin" / tool
        script.write_text(f'#!/bin/sh\necho "{tool} $*" >> "{log}"\n')
        script.chmod(0o755)
    return venv, log


def calls(log: Path) -> list[str]:
    return log.read_text().splitlines() if log.exists() else []


def test_make_docs_uses_a_venv_it_did_not_create_as_it_is(tmp_path: Path) -> None:
    venv, log = foreign_venv(tmp_path, ("python", "mkdocs"))
    done = make("docs", f"VENV={venv}")
    assert done.returncode == 0, done.stdout + done.stderr
    assert calls(log) == ["mkdocs build --strict"]  # no "python -m pip install ..."
    assert f"make: {venv} was not created by this Makefile: using it as it is, installing " \
           "nothing into it" in done.stdout
    assert not (venv / ".installed").exists() and not (venv / ".made-by-make").exists()


def test_a_tool_missing_from_a_foreign_venv_is_an_error_saying_so(tmp_path: Path) -> None:
    venv, log = foreign_venv(tmp_path, ("python",))
    done = make("docs", f"VENV={venv}")
    assert done.returncode != 0
    assert f"make: {venv}/bin/mkdocs is missing; {venv} was not created by this Makefile, " \
           "so nothing is installed into it" in done.stdout, done.stdout + done.stderr
    assert calls(log) == []
    for target in ("setup", "test", "lint"):  # nor does any other target install there
        make(target, f"VENV={venv}")
        assert not any("pip" in call for call in calls(log)), (target, calls(log))


def test_make_clean_leaves_a_foreign_venv(tmp_path: Path) -> None:
    venv, _ = foreign_venv(tmp_path, ("python",))
    planned = make("clean", f"VENV={venv}", dry=True)
    assert planned.returncode == 0 and "rm -rf runs .pytest_cache" in planned.stdout
    assert str(venv) not in planned.stdout
    new = tmp_path / "new-venv"
    assert f"rm -rf runs .pytest_cache {new}" in make("clean", f"VENV={new}", dry=True).stdout


def test_a_new_venv_is_created_marked_and_installed_into(tmp_path: Path) -> None:
    new = tmp_path / "new-venv"
    planned = make("docs", f"VENV={new}", dry=True)
    assert planned.returncode == 0, planned.stderr
    lines = planned.stdout.splitlines()
    assert f"test -x {new}/bin/python || python3 -m venv {new}" in lines
    assert f"touch {new}/.made-by-make" in lines
    assert f'{new}/bin/python -m pip install --quiet -e ".[dev]"' in lines
    assert f"NO_MKDOCS_2_WARNING=1 {new}/bin/mkdocs build --strict" in lines
    assert not new.exists()  # -n: nothing ran
