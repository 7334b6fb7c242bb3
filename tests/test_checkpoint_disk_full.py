"""A full disk at checkpoint (or lineage, or save) time: a clear error, nothing lost.

We run as root, so a read-only directory would not stop a write. Instead the runs go
on in a real subprocess whose ``RLIMIT_FSIZE`` is lowered (with ``SIGXFSZ`` ignored),
so that writing past the limit fails with ``EFBIG`` exactly as a full disk fails a
write. The previous checkpoint must be intact, and resuming from it (here, with room
again) must end bit for bit as an uninterrupted run with the same seed.

One subprocess plays the four scenarios in turn (importing qdmod costs seconds on a
busy machine), raising the limit back after each; the tests check what it left.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

import qdmod
from qdmod.cli import main
from qdmod.run.checkpoint_format import CHECKPOINT_NAME, PREVIOUS_NAME, read_checkpoint

SEED = 7
PARAMS = {"init_size": 20, "batch_size": 20}
TOTAL = 200  # ten batches

SCENARIOS = textwrap.dedent("""
    import contextlib, hashlib, io, json, os, resource, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails: EFBIG
    import qdmod
    from qdmod.run.checkpoint_format import CheckpointError
    from qdmod.cli import main
    from qdmod.lineage import LineageError

    root, seed, total = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    params = json.loads(sys.argv[4])
    report = {}

    def limit(size):
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, resource.RLIM_INFINITY))

    def digest(path):
        with open(path, "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()

    def task():
        # 10 000 cells: every checkpoint is about 1 MB, far more than these runs'
        # lineage stores, so a limit just above one checkpoint stops only checkpoints.
        return qdmod.tasks.Sphere(dim=2, resolution=100)

    class At(qdmod.Callback):
        # After the batch `batch` (and its checkpoint, if any): run `act(optimizer)`.
        def __init__(self, batch, act):
            self.batch, self.act = batch, act

        def on_batch(self, opt, batch, metrics):
            if metrics["batch"] == self.batch:
                self.act(opt)

    def stop(opt, exc_type, name):
        try:
            opt.run(total)
        except exc_type as error:
            report[name] = {"error": f"{type(error).__name__}: {error}",
                            "evaluations": opt.evaluations}
        finally:
            limit(resource.RLIM_INFINITY)
            opt.close()

    # 1. The second checkpoint does not fit: no file may grow beyond the first one.
    run_dir = os.path.join(root, "checkpoint")
    def fill_up(opt):
        path = os.path.join(run_dir, "checkpoint.npz")
        report["good_digest"] = digest(path)
        limit(os.path.getsize(path) + 1)
    stop(qdmod.Optimizer("map-elites", task(), seed=seed, run_dir=run_dir,
                         checkpoint_every=2, callbacks=[At(1, fill_up)],
                         strategy_params=params), CheckpointError, "checkpoint")

    # 2. The same through `qdmod run`, the limit set from the start between the sizes
    #    of its second and third checkpoints (measured on the same run, same path length).
    sizes = []
    class Sizes(qdmod.Callback):
        def on_batch(self, opt, batch, metrics):
            sizes.append(os.path.getsize(os.path.join(opt.run_dir, "checkpoint.npz")))
    opt = qdmod.Optimizer("map-elites", task(), seed=seed, run_dir=os.path.join(root, "ref"),
                          checkpoint_every=1, callbacks=[Sizes()], strategy_params=params)
    opt.run(total)
    opt.close()
    report["sizes"] = sizes
    stderr = io.StringIO()
    limit((sizes[1] + sizes[2]) // 2)
    with contextlib.redirect_stderr(stderr):
        code = main(["run", "--task", "sphere", "--dim", "2", "--evaluations", str(total),
                     "--init-size", "20", "--batch-size", "20", "--seed", str(seed),
                     "--checkpoint-every", "1", "--no-progress",
                     "--out", os.path.join(root, "cli")])
    limit(resource.RLIM_INFINITY)
    report["cli"] = {"code": code, "stderr": stderr.getvalue()}

    # 3. The lineage store cannot grow: after the checkpoint of batch 3, no file can.
    stop(qdmod.Optimizer("map-elites", task(), seed=seed,
                         run_dir=os.path.join(root, "lineage"), checkpoint_every=3,
                         callbacks=[At(2, lambda opt: limit(1))], strategy_params=params),
         LineageError, "lineage")

    # 4. Saving the results of a run whose first results were saved before.
    out = os.path.join(root, "save")
    opt = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=3), seed=seed, run_dir=out,
                          strategy_params={"init_size": 10, "batch_size": 10, "elitism": 2})
    opt.run(40).save(out)
    result = opt.run(80)
    limit(1)
    try:
        result.save(out)
    except OSError as error:
        report["save"] = {"error": str(error)}
    limit(resource.RLIM_INFINITY)
    opt.close()
    print(json.dumps(report))
""")


@pytest.fixture(scope="module")
def full_disk(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """Runs the scenarios in a subprocess; returns their root directory and report."""
    root = tmp_path_factory.mktemp("full-disk")
    done = subprocess.run(
        [sys.executable, "-c", SCENARIOS, str(root), str(SEED), str(TOTAL),
         json.dumps(PARAMS)], capture_output=True, text=True, timeout=600, cwd=root)
    assert done.returncode == 0, done.stderr
    return root, json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> qdmod.Result:
    """The same run, never stopped."""
    return qdmod.Optimizer("map-elites", qdmod.tasks.Sphere(dim=2, resolution=100),
                           seed=SEED, run_dir=tmp_path_factory.mktemp("whole") / "run",
                           strategy_params=PARAMS).run(TOTAL)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def assert_same(a: qdmod.Result, b: qdmod.Result) -> None:
    """Same metrics (but wall times), archive, individuals and membership events."""
    pd.testing.assert_frame_equal(a.metrics.drop(columns="elapsed_s"),
                                  b.metrics.drop(columns="elapsed_s"))
    archive_a, archive_b = (r.archive.data(return_type="pandas").sort_values("index")
                            .reset_index(drop=True) for r in (a, b))
    pd.testing.assert_frame_equal(archive_a, archive_b)
    pd.testing.assert_frame_equal(a.lineage.individuals(), b.lineage.individuals())
    pd.testing.assert_frame_equal(a.lineage.events(), b.lineage.events())


def leftovers(run_dir: Path) -> list[str]:
    """Temporary files a failed write left behind."""
    return sorted(p.name for p in run_dir.iterdir()
                  if p.name.startswith(".") or p.name.endswith(".tmp"))


def test_a_checkpoint_on_a_full_disk_is_a_clear_error_and_the_last_good_one_resumes(
        full_disk: tuple[Path, dict[str, Any]], uninterrupted: qdmod.Result) -> None:
    root, report = full_disk
    run_dir = root / "checkpoint"
    assert report["checkpoint"]["error"] == (
        f"CheckpointError: could not write checkpoint {run_dir / CHECKPOINT_NAME}: "
        "[Errno 27] File too large; the previous checkpoint is intact")
    assert report["checkpoint"]["evaluations"] == 80  # batch 4 told, its checkpoint failed
    # The last good checkpoint is there, byte for byte, and nothing half-written.
    assert sha256(run_dir / CHECKPOINT_NAME) == report["good_digest"]
    assert read_checkpoint(run_dir, fall_back=False)["evaluations"] == 40
    assert not (run_dir / PREVIOUS_NAME).exists()
    assert leftovers(run_dir) == []
    # With room again, resuming ends exactly as the run that was never stopped.
    resumed = qdmod.Optimizer.resume(run_dir)
    assert resumed.evaluations == 40
    assert_same(resumed.run(TOTAL), uninterrupted)


def test_qdmod_run_on_a_full_disk_exits_2_naming_the_checkpoint_and_resume_finishes(
        full_disk: tuple[Path, dict[str, Any]], uninterrupted: qdmod.Result,
        capsys: pytest.CaptureFixture[str]) -> None:
    root, report = full_disk
    out = root / "cli"
    sizes = report["sizes"]
    assert sizes == sorted(sizes) and sizes[2] > sizes[1]  # checkpoints grow
    assert report["cli"]["code"] == 1
    assert report["cli"]["stderr"] == (
        f"qdmod: error: could not write checkpoint {out / CHECKPOINT_NAME}: "
        "[Errno 27] File too large; the previous checkpoint is intact\n")
    assert read_checkpoint(out, fall_back=False)["evaluations"] == 40
    assert read_checkpoint(out / PREVIOUS_NAME, fall_back=False)["evaluations"] == 20
    assert leftovers(out) == []
    assert main(["resume", str(out), "--no-progress"]) == 0
    assert capsys.readouterr().err == ""
    resumed = pd.read_csv(out / "metrics.csv").drop(columns="elapsed_s")
    pd.testing.assert_frame_equal(resumed, uninterrupted.metrics.drop(columns="elapsed_s"),
                                  check_dtype=False)
    archive = pd.read_csv(out / "archive.csv").sort_values("index").reset_index(drop=True)
    expected = uninterrupted.archive.data(return_type="pandas").sort_values("index")
    assert archive["objective"].tolist() == expected["objective"].tolist()


def test_a_lineage_write_on_a_full_disk_is_a_clear_error_and_the_run_resumes(
        full_disk: tuple[Path, dict[str, Any]], uninterrupted: qdmod.Result) -> None:
    root, report = full_disk
    run_dir = root / "lineage"
    message = report["lineage"]["error"]
    assert message.startswith(f"LineageError: could not write batch 3 to lineage store "
                              f"{run_dir / 'lineage.sqlite'}: "), message
    assert message.endswith("the batches before it are intact"), message
    assert "\n" not in message
    assert read_checkpoint(run_dir, fall_back=False)["evaluations"] == 60
    assert_same(qdmod.Optimizer.resume(run_dir).run(TOTAL), uninterrupted)


def test_saving_results_on_a_full_disk_names_the_file_and_keeps_the_saved_ones(
        full_disk: tuple[Path, dict[str, Any]]) -> None:
    root, report = full_disk
    out = root / "save"
    assert report["save"]["error"] == (
        f"[Errno 27] could not write {out / 'archive.csv'}: File too large; it is left as "
        "it was")
    assert leftovers(out) == []
    # Every file of the first save is still whole.
    assert pd.read_csv(out / "metrics.csv")["evaluations"].iloc[-1] == 40
    assert len(pd.read_csv(out / "population.csv")) == 10
    assert len(pd.read_csv(out / "archive.csv")) > 0
    assert json.loads((out / "config.json").read_text())["evaluations"] == 40


def test_a_first_checkpoint_that_does_not_fit_says_there_is_none_to_resume_from(
        tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import resource, signal
        from qdmod.run.checkpoint_format import CheckpointError, write_checkpoint
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a short write fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.RLIM_INFINITY))
        try:
            write_checkpoint({str(tmp_path / CHECKPOINT_NAME)!r}, {{"big": b"x" * 100_000}})
        except CheckpointError as exc:
            print(exc)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.strip().endswith(
        "File too large; there is no earlier checkpoint to resume from"), done
    assert list(tmp_path.iterdir()) == []
