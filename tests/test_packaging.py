"""Packaging: the version in one place, the core dependencies and the extras of
pyproject.toml, and the package versions a run records (``qdmod.versions``)."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import qdmod
import qdmod.versions
from qdmod.optional import EXTRAS
from qdmod.versions import RECORDED_PACKAGES, package_versions

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
#: Core dependencies: what every run needs.
CORE = {"numpy", "scipy", "pandas", "ribs", "pymoo", "deap", "gymnasium", "tqdm"}


def _name(requirement: str) -> str:
    """The distribution a requirement names, extras included (``dask[distributed]``)."""
    return re.match(r"[A-Za-z0-9_.\-]+(\[[^\]]*\])?", requirement).group(0).lower()


def test_the_version_is_written_once_in_qdmod_and_read_by_pyproject() -> None:
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "qdmod.versions.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+((a|b|rc)\d+)?(\.post\d+)?(\.dev\d+)?",
                        qdmod.__version__)
    written = [p.relative_to(ROOT) for p in sorted((ROOT / "qdmod").rglob("*.py"))
               if qdmod.__version__ in p.read_text()]
    assert written == [Path("qdmod/versions.py")]
    assert qdmod.versions.__version__ is qdmod.__version__


def test_the_installed_metadata_has_that_version() -> None:
    assert qdmod.__version__ == importlib.metadata.version("qdmod")


def test_qdmod_version_prints_it() -> None:
    commands = [[sys.executable, "-c", "from qdmod.cli import main; main()", "--version"]]
    script = Path(sys.executable).with_name("qdmod")  # the installed console script
    if script.is_file():
        commands.append([str(script), "--version"])
    for command in commands:
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == f"qdmod {qdmod.__version__}"


def test_the_core_dependencies_are_what_every_run_needs() -> None:
    assert {_name(r) for r in PYPROJECT["project"]["dependencies"]} == CORE


def test_the_extras_install_the_optional_packages() -> None:
    extras = PYPROJECT["project"]["optional-dependencies"]
    named = {extra: {_name(r) for r in requirements} for extra, requirements in extras.items()}
    for extra, packages in EXTRAS.items():
        if extra != "all":
            assert named[extra] == set(packages), extra
    assert len(extras["all"]) == 1 and extras["all"][0].startswith("qdmod[")
    assert set(re.findall(r"\w+", extras["all"][0].partition("[")[2])) == set(EXTRAS) - {"all"}
    # make setup / run / test install .[dev]: everything, and the tools.
    assert "qdmod[all]" in named["dev"] and {"pytest", "hypothesis", "ruff"} <= named["dev"]
    makefile = (ROOT / "Makefile").read_text()
    assert 'pip install --quiet -e ".[dev]"' in makefile


def test_package_versions_lists_installed_packages_and_skips_missing_ones() -> None:
    versions = package_versions()
    assert next(iter(versions)) == "qdmod" and versions["qdmod"] == qdmod.__version__
    assert versions["numpy"] == importlib.metadata.version("numpy")
    assert set(versions) <= set(RECORDED_PACKAGES)
    assert {"ribs", "pymoo", "deap", "numpy", "pandas"} <= set(versions)
    assert package_versions(["pandas", "no-such-distribution-of-qdmod", "numpy"]) == {
        "pandas": importlib.metadata.version("pandas"),
        "numpy": importlib.metadata.version("numpy")}
    assert package_versions([]) == {}


@pytest.mark.parametrize("bad", ["numpy", b"numpy", [3], [""], None])
def test_package_versions_refuses_what_is_not_a_list_of_names(bad: object) -> None:
    with pytest.raises(TypeError, match="packages"):
        package_versions(bad)  # type: ignore[arg-type]
