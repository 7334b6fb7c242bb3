"""A run folder's files that cannot be read give one-line errors naming the file.

The copies damaged here look written by qdmod 0.1 (no manifest, no qdmod version in
``config.json``): the readers' own errors are tested, which the manifest check
(tests/test_manifest.py) would otherwise report first.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import qdmod
from qdmod.analysis import load_run, load_runs
from qdmod.cli import main
from qdmod.run.files import RunFolderError, read_csv, read_json

from helpers import as_before_manifests


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run") / "r"
    qdmod.Optimizer("ga", qdmod.tasks.Arm(dof=4), seed=1, run_dir=out,
                    strategy_params={"init_size": 20, "batch_size": 20}).run(60).save(out)
    return out


def unchecked_copy(finished: Path, target: Path) -> Path:
    """A copy of the run folder ``finished`` as qdmod 0.1 wrote it: no manifest."""
    return as_before_manifests(shutil.copytree(finished, target))


@pytest.mark.parametrize("text, message", [
    ("", r"config\.json is not valid JSON \(line 1, column 1: Expecting value\)"),
    ('{"strategy": "ga",\n "seed": }', r"config\.json is not valid JSON \(line 2, column 10"),
    ("[1, 2]", r"config\.json must hold a JSON object, not list"),
    (b"\xff\xfe{", r"config\.json cannot be read"),
])
def test_a_bad_config_is_an_error_naming_the_file_and_where(finished, tmp_path, text,
                                                            message) -> None:
    copy = unchecked_copy(finished, tmp_path / "copy")
    target = copy / "config.json"
    target.write_bytes(text) if isinstance(text, bytes) else target.write_text(text)
    with pytest.raises(RunFolderError, match=message):
        load_run(copy)
    with pytest.raises(qdmod.QdmodError):  # and it is a qdmod error
        read_json(target)


@pytest.mark.parametrize("damage, message", [
    (lambda text: "", r"metrics\.csv is empty"),
    (lambda text: text.replace("best_fitness", "best"), r"lacks the column\(s\) best_fitness"),
    (lambda text: text.splitlines()[0].split(",", 2)[2] + "\n",
     r"lacks the column\(s\) evaluations"),
])
def test_a_damaged_metrics_table_is_an_error_naming_the_file(finished, tmp_path, damage,
                                                             message) -> None:
    copy = unchecked_copy(finished, tmp_path / "copy")
    metrics = copy / "metrics.csv"
    metrics.write_text(damage(metrics.read_text()))
    with pytest.raises(RunFolderError, match=message):
        load_runs([copy])  # as qdmod analyse reads it


def test_qdmod_analyse_reports_it_in_one_line(finished, tmp_path, capsys) -> None:
    copy = unchecked_copy(finished, tmp_path / "copy")
    (copy / "config.json").write_text("{")
    assert main(["analyse", str(copy), "--out", str(tmp_path / "report")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "config.json is not valid JSON" in err, err
    assert "Traceback" not in err


def test_good_files_read_back(finished) -> None:
    assert read_json(finished / "config.json")["strategy"] == "ga"
    assert len(read_csv(finished / "metrics.csv", ("evaluations",))) == 3
