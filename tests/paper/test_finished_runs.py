"""Finished runs packed where they can be committed, and a suite rebuilt from them alone.

The suite runs on the surrogate task at smoke scale (seconds); the robot task's checks
of the best robots are tested with the smoke suite in ``test_bench_paper.py``.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import tarfile
from pathlib import Path

import pandas as pd
import pytest

from qdmod.cli import main
from qdmod.paper.finished import (
    FINISHED_DIR,
    NOT_PACKED,
    finished_path,
    pack,
    unpack,
)
from qdmod.paper.plan import SURROGATE_TASK, plan
from qdmod.paper.runner import COMPLETE, run_directory
from qdmod.paper.scales import SCALES
from qdmod.run.checkpoint_format import CHECKPOINT_NAME
from qdmod.run.files import RunFolderError

SMOKE = SCALES["smoke"]
COMMAND = ["bench", "paper", "--scale", "smoke", "--task", "surrogate", "--experiments",
           "performance", "--formats", "png"]


def _run(out: Path) -> str:
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main([*COMMAND, "--out", str(out)]) == 0
    return buffer.getvalue()


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The surrogate's performance runs at smoke scale, finished and packed."""
    out = tmp_path_factory.mktemp("finished") / "suite"
    _run(out)
    return out


def _specs() -> list:
    return plan(SMOKE, ("performance",), SURROGATE_TASK)


def test_every_finished_run_is_packed_without_its_checkpoints(suite: Path) -> None:
    for spec in _specs():
        packed = finished_path(suite, spec)
        assert packed == suite / FINISHED_DIR / f"{spec.key}.tar.xz"
        with tarfile.open(packed, "r:xz") as tar:
            names = set(tar.getnames())
        directory = run_directory(suite, spec)
        assert (directory / CHECKPOINT_NAME).is_file()   # the run folder still has it
        assert names == {p.name for p in directory.iterdir()} - NOT_PACKED
        assert {COMPLETE, "metrics.csv", "population.csv", "population_genomes.jsonl",
                "lineage.sqlite", "config.json", "manifest.json"} <= names


def test_packing_the_same_run_twice_gives_the_same_bytes(suite: Path, tmp_path: Path
                                                         ) -> None:
    spec = _specs()[0]
    again = pack(run_directory(suite, spec), tmp_path / "again.tar.xz")
    assert again.read_bytes() == finished_path(suite, spec).read_bytes()


def test_a_fresh_clone_skips_every_committed_run_and_rebuilds_the_same_report(
        suite: Path, tmp_path: Path) -> None:
    clone = tmp_path / "clone"
    clone.mkdir()
    shutil.copytree(suite / FINISHED_DIR, clone / FINISHED_DIR)
    shutil.copy(suite / "suite.json", clone / "suite.json")
    log = _run(clone)
    specs = _specs()
    assert f"unpacked {len(specs)} finished run(s)" in log
    assert log.count(": skipped, ") == len(specs) and ": ran, " not in log
    for spec in specs:
        for name in ("metrics.csv", "population.csv", "lineage.sqlite"):
            assert ((run_directory(clone, spec) / name).read_bytes()
                    == (run_directory(suite, spec) / name).read_bytes()), name
    pd.testing.assert_frame_equal(
        pd.read_csv(clone / "runs.csv").drop(columns="run_seconds"),
        pd.read_csv(suite / "runs.csv").drop(columns="run_seconds"))
    assert f"Runs complete: {len(specs)} of {len(specs)}" in (clone / "report.md").read_text()


def test_the_report_counts_the_runs_committed_so_far(suite: Path, tmp_path: Path) -> None:
    partial = tmp_path / "partial"
    specs = _specs()
    kept = specs[:2]
    for spec in kept:
        target = finished_path(partial, spec)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(finished_path(suite, spec), target)
    shutil.copy(suite / "suite.json", partial / "suite.json")
    with contextlib.redirect_stdout(io.StringIO()):
        assert main([*COMMAND, "--out", str(partial), "--report-only"]) == 0
    assert (f"Runs complete: {len(kept)} of {len(specs)}"
            in (partial / "report.md").read_text())
    assert sorted(pd.read_csv(partial / "runs.csv")["key"]) == sorted(s.key for s in kept)


def test_a_broken_packed_file_is_named_and_loses_nothing(suite: Path, tmp_path: Path
                                                        ) -> None:
    broken = tmp_path / "broken.tar.xz"
    broken.write_bytes(finished_path(suite, _specs()[0]).read_bytes()[:200])
    target = tmp_path / "run"
    target.mkdir()
    (target / "metrics.csv").write_text("kept\n")
    with pytest.raises(RunFolderError, match=r"broken\.tar\.xz"):
        unpack(broken, target)
    assert (target / "metrics.csv").read_text() == "kept\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.tar.xz", "run"]


@pytest.mark.parametrize("member", ["../escape.csv", "sub/metrics.csv", CHECKPOINT_NAME])
def test_a_packed_file_with_anything_but_plain_run_files_is_refused(
        tmp_path: Path, member: str) -> None:
    source = tmp_path / "crafted.tar.xz"
    payload = tmp_path / "payload"
    payload.write_text("x\n")
    with tarfile.open(source, "w:xz") as tar:
        tar.add(payload, arcname=member)
    with pytest.raises(RunFolderError, match=f"crafted.tar.xz holds '{member}'"):
        unpack(source, tmp_path / "run")
    assert not (tmp_path / "run").exists() and not (tmp_path / "escape.csv").exists()
