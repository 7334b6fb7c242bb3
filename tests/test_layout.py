"""The README's layout section matches the tree, and the tests mirror the package."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
LAYOUT = README[README.index("## Layout"):].split("```")[1]
LISTED = {m.group(1) for m in re.finditer(r"^([\w./-]+/)\s", LAYOUT, re.M)}


def test_every_folder_the_layout_lists_exists() -> None:
    assert LISTED, "no folders found in the README's layout section"
    missing = sorted(folder for folder in LISTED if not (ROOT / folder).is_dir())
    assert not missing, f"the README's layout lists folders that do not exist: {missing}"


def test_every_package_folder_is_listed_once() -> None:
    packages = {f"{p.parent.relative_to(ROOT)}/" for p in (ROOT / "qdmod").rglob("__init__.py")}
    assert not packages - LISTED, f"package folders missing from the layout: " \
                                  f"{sorted(packages - LISTED)}"
    lines = re.findall(r"^([\w./-]+/)\s", LAYOUT, re.M)
    assert len(lines) == len(set(lines)), "a folder is listed twice"


def test_the_tests_mirror_the_package_folders() -> None:
    homes = {p.name for p in (ROOT / "qdmod").iterdir() if (p / "__init__.py").exists()}
    homes.add("benchmarks")  # the performance suite, outside the package
    for folder in (ROOT / "tests").iterdir():
        if folder.is_dir() and any(folder.glob("test_*.py")):
            assert folder.name in homes, f"tests/{folder.name}/ mirrors no package folder"
