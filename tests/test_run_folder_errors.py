"""Run-folder errors of resume and replay: one line naming the file, no traceback.

A full disk during ``qdmod resume`` is simulated as in tests/test_checkpoint_disk_full.py:
a real subprocess whose ``RLIMIT_FSIZE`` is lowered (``SIGXFSZ`` ignored), so a write
past the limit fails with ``EFBIG`` as on a full disk. At every limit tried (from "no
file may grow at all", which stops the lock file, through the lineage store opened,
truncated and written, to the checkpoint of a run without lineage), the resume exits 1
with one line naming the file it could not write; with room again, it ends exactly as
the run that was never stopped.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

import qdmod
from qdmod.cli import main
from qdmod.lineage import LineageStore

PARAMS = {"init_size": 20, "batch_size": 20}
FIRST, TOTAL = 200, 400
#: (run, file size limit in bytes) at which the resume runs out of room; the lineage
#: store (about 53 kB) outgrows everything else, so the checkpoint (16 kB) and the
#: results run out of room in the run without lineage only.
CASES = (("lineage", 1), ("lineage", 4096), ("lineage", 33_000), ("lineage", 70_000),
         ("no-lineage", 8_000))

RESUME_ON_A_FULL_DISK = textwrap.dedent("""
    import contextlib, io, json, resource, shutil, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails: EFBIG
    from qdmod.cli import main
    # qdmod imports pyribs on first use; under the file-size limit that stands in for a
    # full disk, joblib (imported with it) would fail its /dev/shm probe and warn, which
    # a full disk does not cause (/dev/shm is not on it): import it before the limit.
    import ribs.archives, pymoo.algorithms.moo.nsga2, deap.base  # noqa: E401, F401

    sources, root, total = json.loads(sys.argv[1]), sys.argv[2], sys.argv[3]
    report = {}
    for kind, limit in json.loads(sys.argv[4]):
        run = shutil.copytree(sources[kind], f"{root}/{kind}-{limit}")
        err, out = io.StringIO(), io.StringIO()
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                code = main(["resume", str(run), "--evaluations", total, "--no-progress"])
        except BaseException as exc:  # would be a traceback on the command line
            code = f"raised {type(exc).__name__}: {exc}"
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE,
                               (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
        report[f"{kind}-{limit}"] = {"code": code, "stderr": err.getvalue(), "run": str(run),
                                     "kind": kind}
    print(json.dumps(report))
""")


@pytest.fixture(scope="module")
def stopped(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """GA runs of FIRST evaluations, checkpointed and saved, with and without lineage."""
    runs = {}
    for kind in ("lineage", "no-lineage"):
        out = tmp_path_factory.mktemp(kind) / "run"
        with qdmod.Optimizer("ga", qdmod.tasks.Arm(dof=4), seed=6, run_dir=out,
                             checkpoint_every=2, lineage=kind == "lineage",
                             strategy_params=PARAMS) as opt:
            opt.run(FIRST).save(out)
        runs[kind] = str(out)
    return runs


@pytest.fixture(scope="module")
def full_disk(stopped: dict[str, str],
              tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("full")
    done = subprocess.run([sys.executable, "-c", RESUME_ON_A_FULL_DISK, json.dumps(stopped),
                           str(root), str(TOTAL), json.dumps(CASES)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_full_disk_during_resume_is_one_line_naming_the_file(full_disk) -> None:
    named = set()
    assert len(full_disk) == len(CASES)
    for limit, outcome in full_disk.items():
        assert outcome["code"] == 1, (limit, outcome)
        lines = outcome["stderr"].splitlines()
        errors = [line for line in lines if not line.startswith("qdmod: warning: ")]
        assert len(errors) == 1 and errors[0].startswith("qdmod: error: "), (limit, lines)
        assert "Traceback" not in outcome["stderr"]
        match = re.search(re.escape(outcome["run"]) + r"/([\w.-]+)", errors[0])
        assert match, (limit, errors[0])
        named.add(match.group(1))
        assert re.search(r"File too large|disk (I/O error|is full)|database or disk is full",
                         errors[0]), errors[0]
    # From the lock file to the lineage store and the checkpoint: each as itself.
    assert named == {"run.lock", "lineage.sqlite", "checkpoint.npz"}, named


def test_with_room_again_the_resume_ends_as_the_uninterrupted_run(full_disk, tmp_path,
                                                                  capsys) -> None:
    whole = qdmod.Optimizer("ga", qdmod.tasks.Arm(dof=4), seed=6, run_dir=tmp_path / "w",
                            strategy_params=PARAMS).run(TOTAL)
    expected = whole.metrics.drop(columns="elapsed_s")
    for limit, outcome in full_disk.items():
        run = Path(outcome["run"])
        capsys.readouterr()
        assert main(["resume", str(run), "--evaluations", str(TOTAL), "--no-progress"]) == 0, (
            limit, capsys.readouterr().err)
        resumed = pd.read_csv(run / "metrics.csv").drop(columns="elapsed_s")
        pd.testing.assert_frame_equal(resumed, expected, check_dtype=False)
        if outcome["kind"] == "lineage":
            with LineageStore(run / "lineage.sqlite", readonly=True) as store:
                pd.testing.assert_frame_equal(store.individuals(),
                                              whole.lineage.individuals())


def fails_in_one_line(argv: list[str], capsys) -> str:
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err, (argv, err)
    return err.strip()


def test_replay_and_resume_of_a_missing_or_unreadable_source_name_it(tmp_path,
                                                                     capsys) -> None:
    missing = tmp_path / "no" / "such-run"
    assert fails_in_one_line(["replay", str(missing)], capsys) == (
        f"qdmod: error: no run folder or morphology file {missing}")
    binary = tmp_path / "robot.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    assert fails_in_one_line(["replay", str(binary)], capsys).startswith(
        f"qdmod: error: {binary} cannot be read as a morphology JSON file: ")
    not_json = tmp_path / "robot2.json"
    not_json.write_text("{not json")
    assert fails_in_one_line(["replay", str(not_json)], capsys).startswith(
        f"qdmod: error: {not_json}: ")
    assert fails_in_one_line(["resume", str(missing), "--no-progress"], capsys) == (
        f"qdmod: error: no checkpoint at {missing}: there is no such run folder")
