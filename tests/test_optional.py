"""Optional dependencies: the core runs without them, and a missing one is a clear error
naming the extra that installs it (``qdmod.optional``).

The packages are made missing for real, in a subprocess whose ``sys.modules`` maps them
to None before anything is imported (Python then refuses to import them).
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

import qdmod
from qdmod.optional import EXTRAS, MissingDependencyError, optional_import, require

ROOT = Path(__file__).resolve().parents[1]
QDMOD_DIR = ROOT / "qdmod"
#: The optional top-level modules, with the extra and the distribution that install them.
OPTIONAL = {
    "pybullet": ("robots", "pybullet"),
    "PIL": ("robots", "pillow"),
    "mujoco": ("mujoco", "mujoco"),
    "rerun": ("rerun", "rerun-sdk"),
    "dask": ("dask", "dask[distributed]"),
    "distributed": ("dask", "dask[distributed]"),
    "statsmodels": ("analysis", "statsmodels"),
    "matplotlib": ("analysis", "matplotlib"),
}


def run_without(modules: list[str], code: str, timeout: float = 240) -> Any:
    """Runs ``code`` in a fresh interpreter in which ``modules`` cannot be imported;
    returns the JSON object the code printed last."""
    prelude = "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in modules)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    done = subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_core_imports_and_runs_without_any_optional_package(tmp_path: Path) -> None:
    out = run_without(list(OPTIONAL), f"""
        import io, json, contextlib
        import qdmod, qdmod.tasks, qdmod.cli, qdmod.errors, qdmod.optional, qdmod.versions
        opt = qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=4, resolution=5), seed=1,
                              strategy_params={{"init_size": 20, "batch_size": 20}},
                              lineage=False)
        evaluations = int(opt.run(60).metrics["evaluations"].iloc[-1])
        opt.close()
        from qdmod.cli import main
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            status = main(["run", "--task", "sphere", "--dim", "3", "--evaluations", "40",
                           "--init-size", "20", "--batch-size", "20", "--no-progress",
                           "--out", {str(tmp_path / "run")!r}])
            analyse = main(["analyse", {str(tmp_path / "run")!r},
                            "--out", {str(tmp_path / "report")!r}])
        print(json.dumps({{"evaluations": evaluations, "status": status, "analyse": analyse,
                          "stderr": stderr.getvalue()}}))
    """)
    assert out["evaluations"] == 60
    assert out["status"] == 0 and (tmp_path / "run" / "metrics.csv").is_file()
    # The command that needs an extra says which, in one line.
    assert out["analyse"] == 1
    assert out["stderr"].strip().splitlines()[-1] == (
        "qdmod: error: qdmod.analysis (figures and reports) needs matplotlib: "
        "pip install 'qdmod[analysis]'")


def test_importing_qdmod_imports_no_optional_package() -> None:
    """With everything installed, ``import qdmod`` (and its tasks, its command line
    module) still imports none of them: they load when first used."""
    out = run_without([], f"""
        import json
        import qdmod, qdmod.tasks, qdmod.cli, qdmod.errors, qdmod.optional, qdmod.versions
        qdmod.tasks.Sphere(dim=3)
        print(json.dumps(sorted(m for m in {list(OPTIONAL)!r} if m in sys.modules)))
    """)
    assert out == []


#: (missing module, code that needs it, the error's purpose).
CASES = [
    ("pybullet", "import qdmod.robots.simulation", "the modular-robot benchmark"),
    ("pybullet", "qdmod.robots.Locomotion()", "the modular-robot benchmark"),
    ("pybullet", "import gymnasium; gymnasium.make('qdmod/ModularRobot-v0')",
     "the modular-robot benchmark"),
    ("PIL", "import qdmod.robots.replay", "the robot replay (qdmod replay)"),
    ("mujoco", "qdmod.robots.Locomotion(engine='mujoco')", "the MuJoCo engine (engine='mujoco')"),
    ("mujoco", "import qdmod.robots.mujoco_world as w\nw.MujocoWorld()",
     "the MuJoCo engine (engine='mujoco')"),
    ("mujoco", "import gymnasium; gymnasium.make('qdmod/ModularRobot-v0', engine='mujoco')",
     "the MuJoCo engine (engine='mujoco')"),
    ("rerun", "qdmod.RerunLogger", "the Rerun viewer (qdmod.viewer)"),
    ("rerun", "import qdmod.viewer.blueprint", "the Rerun viewer (qdmod.viewer)"),
    ("distributed", "from qdmod.evaluation.cluster import connect_scheduler\n"
                    "connect_scheduler('tcp://127.0.0.1:1')", "evaluating on a Dask cluster"),
    ("statsmodels", "import qdmod.analysis.statistics", "qdmod.analysis (statistics)"),
    ("statsmodels", "import qdmod.paper.report", "the paper's report (qdmod.paper)"),
    ("matplotlib", "import qdmod.analysis", "qdmod.analysis (figures and reports)"),
    ("matplotlib", "import qdmod.paper.figures", "the paper's report (qdmod.paper)"),
]


@pytest.mark.parametrize("module", sorted({m for m, _, _ in CASES}))
def test_a_missing_optional_package_is_an_error_naming_its_extra(module: str) -> None:
    cases = [(code, purpose) for m, code, purpose in CASES if m == module]
    results = run_without([module], f"""
        import importlib, json
        import qdmod
        out = []
        for code in {[code for code, _ in cases]!r}:
            try:  # a module whose import failed is not kept: each case imports afresh
                exec(code, {{"qdmod": qdmod}})
            except qdmod.QdmodError as exc:
                out.append({{"type": type(exc).__name__, "message": str(exc),
                             "import_error": isinstance(exc, ImportError),
                             "extra": exc.extra, "package": exc.package,
                             "cause": type(exc.__cause__).__name__}})
            else:
                out.append(None)
        print(json.dumps(out))
    """)
    extra, package = OPTIONAL[module]
    for (code, purpose), got in zip(cases, results, strict=True):
        assert got is not None, f"{code!r} worked without {module}"
        assert got["type"] == "MissingDependencyError" and got["import_error"], got
        assert got["message"] == f"{purpose} needs {package}: pip install 'qdmod[{extra}]'"
        assert (got["extra"], got["package"]) == (extra, package)
        assert got["cause"] == "ModuleNotFoundError"


def test_require_imports_or_raises_an_import_error_that_is_a_qdmod_error() -> None:
    assert require("json", extra="analysis", purpose="a test") is json
    assert require("os.path", extra="analysis", purpose="a test") is os.path
    with pytest.raises(ImportError) as info:
        require("no_such_module_of_qdmod", extra="robots", purpose="the robot test")
    error = info.value
    assert isinstance(error, MissingDependencyError) and isinstance(error, qdmod.QdmodError)
    assert str(error) == ("the robot test needs no_such_module_of_qdmod: "
                          "pip install 'qdmod[robots]'")
    assert error.name == "no_such_module_of_qdmod" and error.extra == "robots"
    assert isinstance(error.__cause__, ModuleNotFoundError)
    with pytest.raises(MissingDependencyError, match=re.escape("pip install 'qdmod[rerun]'")):
        with optional_import("no_such_module_of_qdmod", extra="rerun", purpose="a test"):
            import no_such_module_of_qdmod  # noqa: F401


def test_a_package_that_is_installed_but_broken_shows_why(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    package = tmp_path / "broken_optional_package"
    package.mkdir()
    (package / "__init__.py").write_text("import no_such_dependency_of_it\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(MissingDependencyError) as info:
        require("broken_optional_package", extra="analysis", purpose="a test")
    assert str(info.value) == (
        "a test needs broken_optional_package: pip install 'qdmod[analysis]' (importing "
        "broken_optional_package failed: No module named 'no_such_dependency_of_it')")
    sys.modules.pop("broken_optional_package", None)


@pytest.mark.parametrize(("kwargs", "error", "named"), [
    ({"module": "json", "extra": "graphics", "purpose": "x"}, ValueError, "extra"),
    ({"module": "json", "extra": "all", "purpose": ""}, TypeError, "purpose"),
    ({"module": "", "extra": "all", "purpose": "x"}, TypeError, "module"),
    ({"module": 3, "extra": "all", "purpose": "x"}, TypeError, "module"),
])
def test_require_checks_its_own_arguments(kwargs: dict, error: type[Exception],
                                          named: str) -> None:
    with pytest.raises(error, match=named):
        require(**kwargs)


def test_the_extras_are_those_of_the_docs() -> None:
    assert set(EXTRAS) == {"robots", "mujoco", "rerun", "dask", "analysis", "all"}
    assert set(EXTRAS["all"]) == {p for e, ps in EXTRAS.items() if e != "all" for p in ps}
    assert {extra for extra, _ in OPTIONAL.values()} == set(EXTRAS) - {"all"}


def _imports(tree: ast.AST) -> list[tuple[ast.stmt, list[ast.AST]]]:
    """Every import statement of ``tree`` with the chain of its enclosing nodes."""
    found = []

    def visit(node: ast.AST, parents: list[ast.AST]) -> None:
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append((node, parents))
        for child in ast.iter_child_nodes(node):
            visit(child, [*parents, node])

    visit(tree, [])
    return found


def test_every_import_of_an_optional_package_goes_through_qdmod_optional() -> None:
    """No module of qdmod imports pybullet, rerun, dask, statsmodels, matplotlib or PIL
    but inside ``with optional_import(<that package>, ...)`` (``require`` imports by
    name, so it has no import statement)."""
    bare = []
    for path in sorted(QDMOD_DIR.rglob("*.py")):
        for node, parents in _imports(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""])
            for name in names:
                top = name.partition(".")[0]
                if top not in OPTIONAL or getattr(node, "level", 0):
                    continue
                guarded = any(
                    isinstance(p, ast.With) and any(
                        isinstance(item.context_expr, ast.Call)
                        and getattr(item.context_expr.func, "id", "") == "optional_import"
                        and item.context_expr.args
                        and getattr(item.context_expr.args[0], "value", "") == top
                        for item in p.items)
                    for p in parents)
                if not guarded and not any(isinstance(p, ast.If) and "TYPE_CHECKING" in
                                           ast.unparse(p.test) for p in parents):
                    bare.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {name}")
    assert bare == []
