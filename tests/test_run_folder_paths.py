"""A run folder refers to its own files relative to itself: a killed run, copied and
resumed from another working directory, writes only into the copy and ends as an
uninterrupted run; the original is left byte for byte as it was."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from qdmod.lineage import LineageStore
from qdmod.run.checkpoint_format import read_checkpoint

from helpers import kill_when_ready

RUN = ["run", "--task", "arm", "--dim", "6", "--evaluations", "10000", "--batch-size", "20",
       "--init-size", "20", "--seed", "2", "--checkpoint-every", "2"]


def qdmod_command(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "qdmod.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.filterwarnings("ignore:no checkpoint at")  # killed between two renames
def test_a_copied_killed_run_resumes_from_elsewhere_into_the_copy_only(tmp_path) -> None:
    here, elsewhere, whole = (tmp_path / name for name in ("here", "elsewhere", "whole"))
    for folder in (here, elsewhere, whole):
        folder.mkdir()
    script = textwrap.dedent(f"""
        import os, sys
        os.chdir({str(here)!r})
        from qdmod.cli import main
        sys.exit(main({[*RUN, "--out", "r1"]!r}))
    """)
    original = here / "r1"
    kill_when_ready(script, lambda: read_checkpoint(original, fall_back=False)["evaluations"]
                    >= 400)
    assert read_checkpoint(original)["evaluations"] < 10000, "the run ended before the kill"
    assert read_checkpoint(original)["callbacks"]["lineage"]["path"] == "lineage.sqlite"
    shutil.copytree(original, tmp_path / "copy")
    before = files(original)

    resumed = qdmod_command(["resume", str(tmp_path / "copy"), "--evaluations", "10000"],
                            cwd=elsewhere)
    assert resumed.returncode == 0, resumed.stderr
    assert files(original) == before          # the original is untouched
    assert not any(elsewhere.iterdir())       # nothing written where resume ran

    done = qdmod_command([*RUN, "--out", "r"], cwd=whole)
    assert done.returncode == 0, done.stderr
    copy = LineageStore(tmp_path / "copy" / "lineage.sqlite")
    reference = LineageStore(whole / "r" / "lineage.sqlite")
    pd.testing.assert_frame_equal(copy.individuals(), reference.individuals())
    pd.testing.assert_frame_equal(copy.events(), reference.events())
    for name in ("archive.csv", "population.csv"):
        assert (tmp_path / "copy" / name).read_bytes() == (whole / "r" / name).read_bytes()
