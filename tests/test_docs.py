"""The documentation site builds with warnings as errors, and its code matches the API.

``mkdocs build --strict`` fails on any broken link, missing page, missing image,
missing snippet or docstring that mkdocstrings cannot parse. On top of that, every
Python block of the pages must compile, and every ``qdmod`` name the pages mention (in
imports, in code and in inline code) must exist, so renamed API does not rot the docs.
"""

from __future__ import annotations

import ast
import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Pages written by others, checked by the strict build only.
NOT_CHECKED_HERE = {"reproducing-the-paper.md"}
PAGES = [p for p in sorted(DOCS.rglob("*.md")) if p.name not in NOT_CHECKED_HERE]
PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
INLINE_NAME = re.compile(r"`(qdmod(?:\.[A-Za-z_]\w*)+)`")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("mkdocs")
    pytest.importorskip("material")
    pytest.importorskip("mkdocstrings_handlers.python")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stdout}\n{done.stderr}"
    return out


def test_every_page_is_built(site: Path) -> None:
    for page in sorted(DOCS.rglob("*.md")):
        relative = page.relative_to(DOCS).with_suffix("")
        html = site / "index.html" if relative.name == "index" else site / relative / "index.html"
        assert html.is_file(), f"{page} was not built"
    for picture in ("terrain-wall.png", "viewer-robot.png", "ancestry-tree.png",
                    "gym-walker.gif"):
        assert (site / "images" / picture).is_file()


def test_the_paper_page_is_in_the_nav_when_it_exists() -> None:
    config = (ROOT / "mkdocs.yml").read_text()
    if (DOCS / "reproducing-the-paper.md").exists():
        assert re.search(r"^\s+- .*: reproducing-the-paper\.md$", config, re.M)


def test_api_reference_is_generated_from_the_docstrings(site: Path) -> None:
    optimizer = (site / "api" / "optimizer" / "index.html").read_text()
    assert "checkpoint_every" in optimizer and "initial_genomes" in optimizer
    assert "Runs batches until at least" in optimizer  # Optimizer.run's docstring
    robots = (site / "api" / "robots" / "index.html").read_text()
    assert "module_count_space" in robots and "ModularRobotEnv" in robots
    for page in (site / "api").rglob("*.html"):
        text = page.read_text()
        assert ":class:`" not in text and ":func:`" not in text, f"Sphinx role left in {page}"


def test_examples_and_changelog_are_included(site: Path) -> None:
    examples = (site / "examples" / "index.html").read_text()
    for script in sorted((ROOT / "examples").glob("*.py")):
        assert script.name in examples, f"{script.name} is not on the examples page"
    assert "EliteMutation" in examples and "QDMOD_EXAMPLE_BUDGET" in examples
    assert "--8&lt;--" not in examples and "--8<--" not in examples
    extending = (site / "extending" / "index.html").read_text()
    assert "WalkOperators" in extending and "EliteMutation" in extending
    changelog = (site / "changelog" / "index.html").read_text()
    assert "Unreleased" in changelog


def _resolve(dotted: str) -> object:
    """The object a dotted name refers to: the longest importable module, then attributes."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attribute in parts[cut:]:
            obj = getattr(obj, attribute)
        return obj
    raise ModuleNotFoundError(dotted)


def _chain(node: ast.AST) -> list[str] | None:
    """``a.b.c`` as ``["a", "b", "c"]``; None for anything but names and attributes."""
    names = []
    while isinstance(node, ast.Attribute):
        names.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return [node.id, *reversed(names)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(DOCS)))
def test_code_blocks_match_the_api(page: Path) -> None:
    for block in PYTHON_BLOCK.findall(page.read_text()):
        if block.lstrip().startswith("--8<--"):
            continue  # an included example, run by test_examples.py
        tree = ast.parse(block, filename=str(page))
        known: dict[str, object] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("qdmod"):
                module = importlib.import_module(node.module)
                for alias in node.names:
                    known[alias.asname or alias.name] = getattr(module, alias.name)
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "qdmod":
                        module = importlib.import_module(alias.name)
                        if alias.asname:
                            known[alias.asname] = module
                        else:
                            known["qdmod"] = importlib.import_module("qdmod")
        for node in ast.walk(tree):
            chain = _chain(node) if isinstance(node, ast.Attribute) else None
            if chain and chain[0] in known:
                obj = known[chain[0]]
                for attribute in chain[1:]:
                    assert hasattr(obj, attribute), f"{page.name}: no {'.'.join(chain)}"
                    obj = getattr(obj, attribute)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(DOCS)))
def test_qdmod_names_in_the_text_exist(page: Path) -> None:
    for dotted in sorted(set(INLINE_NAME.findall(page.read_text()))):
        try:
            _resolve(dotted)
        except (AttributeError, ModuleNotFoundError) as exc:
            pytest.fail(f"{page.name} mentions `{dotted}`, which does not exist: {exc}")
