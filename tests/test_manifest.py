"""A run folder's manifest: the SHA-256 and size of every file the run wrote, checked.

A saved run lists its files; a changed, truncated, deleted or unlisted file, or a
damaged manifest, is a one-line RunFolderError naming it (and ``qdmod analyse`` exits 1
with it); a folder without a manifest is read without the check if qdmod before 0.2
wrote it, and is an error naming the manifest if a qdmod that writes one did; and a
process killed
at each rename of a save (a real SIGKILL, at the exact moment, through an audit hook in
a forked child) leaves a folder whose every file verifies.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import qdmod
from qdmod.analysis import load_run
from qdmod.cli import main
from qdmod.run.files import RunFolderError
from qdmod.run.manifest import MANIFEST_NAME, manifest_writer, read_manifest, verify

PARAMS = {"init_size": 20, "batch_size": 20}
#: What Result.save writes for a real-vector task, besides the lineage store.
SAVED = ["archive.csv", "config.json", "metrics.csv", "population.csv",
         "population_genomes.npy"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished GA run (with checkpoints and lineage), saved."""
    out = tmp_path_factory.mktemp("run") / "r"
    with qdmod.Optimizer("ga", qdmod.tasks.Arm(dof=4), seed=1, run_dir=out,
                         checkpoint_every=2, strategy_params=PARAMS) as opt:
        opt.run(100).save(out)
    return out


def cli_env() -> dict[str, str]:
    """The environment of a ``python -m qdmod.cli`` child: this checkout's qdmod."""
    return {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_saved_run_lists_every_file_it_wrote_but_lineage_lock_and_checkpoints(
        finished: Path) -> None:
    document = json.loads((finished / MANIFEST_NAME).read_text())
    assert document["format"] == "qdmod.manifest" and "pending" not in document
    files = document["files"]
    assert files.pop("lineage.sqlite") == {"own_checksums": True}  # it is there, that is all
    assert sorted(files) == SAVED
    for name, entry in files.items():
        assert entry == {"sha256": sha256(finished / name),
                         "size": (finished / name).stat().st_size}, name
    on_disk = {p.name for p in finished.iterdir()}
    assert on_disk - set(SAVED) == {MANIFEST_NAME, "lineage.sqlite", "checkpoint.npz",
                                    "checkpoint.previous.npz"}
    assert verify(finished, [*SAVED, "lineage.sqlite", "population_genomes.jsonl"]) is True


def test_a_deleted_lineage_store_is_an_error_a_changed_one_is_left_to_its_checksums(
        finished: Path, tmp_path: Path) -> None:
    copy = shutil.copytree(finished, tmp_path / "copy")
    with open(copy / "lineage.sqlite", "ab") as f:
        f.write(b"\0" * 10)  # not hashed: the store checks its batches itself
    assert verify(copy, ["lineage.sqlite"])
    (copy / "lineage.sqlite").unlink()
    with pytest.raises(RunFolderError, match=r"lineage\.sqlite is missing, but "
                                             r".*manifest\.json lists it"):
        load_run(copy)


def flip_middle(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage, message", [
    (flip_middle, r"metrics\.csv does not match its SHA-256 in .*manifest\.json: it was "
                  r"changed after the run wrote it; restore it from a copy, or re-run the run"),
    (lambda p: p.write_bytes(p.read_bytes()[:100]),
     r"metrics\.csv has 100 bytes, not the \d+ recorded in .*manifest\.json: it was "
     r"truncated or extended"),
    (lambda p: p.write_bytes(p.read_bytes() + b"1,2,3\n"), r"truncated or extended"),
    (lambda p: p.write_bytes(b""), r"metrics\.csv has 0 bytes"),
    (Path.unlink, r"metrics\.csv is missing, but .*manifest\.json lists it: it was deleted"),
])
def test_a_damaged_file_is_a_one_line_error_naming_it_and_what_to_do(
        finished: Path, tmp_path: Path, damage, message, capsys) -> None:
    copy = shutil.copytree(finished, tmp_path / "copy")
    damage(copy / "metrics.csv")
    with pytest.raises(RunFolderError, match=message):
        verify(copy, ["config.json", "metrics.csv"])
    with pytest.raises(RunFolderError, match=message):
        load_run(copy)
    assert verify(copy, ["config.json", "archive.csv"])  # the others are fine
    capsys.readouterr()
    try:
        code = main(["analyse", str(copy), "--out", str(tmp_path / "report")])
    except SystemExit as exit_:  # argparse: a missing metrics.csv is no run directory
        code = exit_.code
    err = capsys.readouterr().err
    # 2: argparse takes a folder without metrics.csv for no run folder; 1: the check's error
    assert code == (2 if damage is Path.unlink else 1), (code, err)
    assert len(err.splitlines()) == 1 and "metrics.csv" in err, err
    assert "Traceback" not in err and not (tmp_path / "report" / "report.md").exists()


def test_a_file_the_run_did_not_write_is_not_taken_for_one_it_did(finished: Path,
                                                                  tmp_path: Path) -> None:
    copy = shutil.copytree(finished, tmp_path / "copy")
    (copy / "population_genomes.jsonl").write_text("{}\n")
    with pytest.raises(RunFolderError, match=r"population_genomes\.jsonl is not listed in "
                                             r".*manifest\.json: the run did not write it"):
        verify(copy, ["population_genomes.jsonl"])


@pytest.mark.parametrize("damage, message", [
    (lambda text: text.replace('"size": ', '"size": 1', 1),
     r"manifest\.json is not a usable manifest: it does not match its own SHA-256"),
    (lambda text: text[: len(text) // 2], r"manifest\.json is not valid JSON"),
    (lambda text: "", r"manifest\.json is not valid JSON"),
    (lambda text: text.replace("qdmod.manifest", "qdmod.manifesto"),
     r"manifest\.json is not a usable manifest: it is not a qdmod manifest"),
])
def test_a_damaged_manifest_is_reported_as_such(finished: Path, tmp_path: Path, damage,
                                                message) -> None:
    copy = shutil.copytree(finished, tmp_path / "copy")
    manifest = copy / MANIFEST_NAME
    manifest.write_text(damage(manifest.read_text()))
    with pytest.raises(RunFolderError, match=message):
        verify(copy, ["metrics.csv"])


def as_written_by(folder: Path, version: str | None) -> None:
    """Makes ``folder``'s config.json record qdmod ``version`` (None: no versions at all)."""
    config = json.loads((folder / "config.json").read_text())
    if version is None:
        del config["versions"]  # qdmod 0.1 recorded none
    else:
        config["versions"]["qdmod"] = version
    (folder / "config.json").write_text(json.dumps(config))


@pytest.mark.parametrize("version", [None, "0.1.0", "0.1.3.dev0"])
def test_a_folder_of_a_qdmod_before_0_2_without_a_manifest_is_read_without_the_check(
        finished: Path, tmp_path: Path, version) -> None:
    copy = shutil.copytree(finished, tmp_path / "copy")
    (copy / MANIFEST_NAME).unlink()
    as_written_by(copy, version)
    (copy / "archive.csv").write_text("index,objective\n0,1.0\n")  # as qdmod 0.1 would
    assert verify(copy, SAVED) is False
    assert len(load_run(copy).archive) == 1


@pytest.mark.parametrize("version", ["0.2.0.dev0", "0.2.0", "0.10.1", "1.0"])
def test_every_qdmod_from_0_2_on_is_taken_for_a_manifest_writer(finished: Path,
                                                                tmp_path: Path,
                                                                version) -> None:
    copy = shutil.copytree(finished, tmp_path / "copy")
    as_written_by(copy, version)
    assert manifest_writer(copy) == version
    (copy / "config.json").write_text("{")  # unreadable: load_run says so itself
    assert manifest_writer(copy) is None


def test_a_deleted_manifest_is_an_error_naming_it_not_an_unchecked_run(
        finished: Path, tmp_path: Path, capsys) -> None:
    """After ``rm manifest.json`` an edited metrics.csv is not analysed as if it were the run's."""
    copy = shutil.copytree(finished, tmp_path / "copy")
    (copy / MANIFEST_NAME).unlink()
    metrics = copy / "metrics.csv"
    lines = metrics.read_text().splitlines()
    header = lines[0].split(",")
    last = lines[-1].split(",")
    last[header.index("best_fitness")] = "1000.0"  # a better run than the one that ran
    metrics.write_text("\n".join([*lines[:-1], ",".join(last)]) + "\n")
    config = json.loads((copy / "config.json").read_text())
    message = (f"{copy / MANIFEST_NAME} is missing, but {copy / 'config.json'} says qdmod "
               f"{config['versions']['qdmod']} wrote the run, which writes one: it was "
               "deleted or moved after the run wrote it, so no file of the run can be "
               "checked; restore it from a copy, or re-run the run")
    with pytest.raises(RunFolderError) as raised:
        load_run(copy)
    assert str(raised.value) == message
    with pytest.raises(RunFolderError, match=r"manifest\.json is missing"):
        verify(copy, ["config.json"])
    done = subprocess.run(
        [sys.executable, "-m", "qdmod.cli", "analyse", str(copy), "--out",
         str(tmp_path / "report"), "--no-figures"],
        capture_output=True, text=True, timeout=300, env=cli_env())
    assert done.returncode == 1, done.stdout
    assert done.stderr == f"qdmod: error: {message}\n", done.stderr
    assert not (tmp_path / "report" / "report.md").exists()
    capsys.readouterr()
    assert main(["resume", str(copy), "--evaluations", "200", "--no-progress"]) == 1
    assert capsys.readouterr().err == f"qdmod: error: {message}\n"


#: Saves a second, longer result over a first one in copies of a folder, each in a forked
#: child killed (SIGKILL, from an audit hook) just before its K-th rename.
KILL_AT_EACH_RENAME = textwrap.dedent("""
    import os, shutil, signal, sys
    import qdmod

    root = sys.argv[1]
    params = {"init_size": 20, "batch_size": 20}
    with qdmod.Optimizer("ga", qdmod.tasks.Arm(dof=4), seed=1, lineage=False,
                         strategy_params=params) as opt:
        first = opt.run(60)
        second = opt.run(120)
    first.save(os.path.join(root, "old"))
    second.save(os.path.join(root, "new"))
    renames = 7  # the pending manifest, five files, the final manifest
    for k in range(renames + 1):
        folder = os.path.join(root, f"kill-{k}")
        shutil.copytree(os.path.join(root, "old"), folder)
        pid = os.fork()
        if pid == 0:
            seen = []
            def hook(event, args, k=k):
                if event == "os.rename" and str(args[1]).startswith(folder):
                    seen.append(args[1])
                    if len(seen) == k + 1:
                        os.kill(os.getpid(), signal.SIGKILL)
            sys.addaudithook(hook)
            second.save(folder)
            os._exit(0)
        _, status = os.waitpid(pid, 0)
        print(k, os.waitstatus_to_exitcode(status), flush=True)
""")


def test_a_save_killed_at_any_rename_leaves_a_folder_that_verifies(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-c", KILL_AT_EACH_RENAME, str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    codes = dict(line.split() for line in done.stdout.splitlines())
    assert all(codes[str(k)] == str(-signal.SIGKILL) for k in range(7)), codes
    assert codes["7"] == "0"  # there is no 8th rename: that save finished
    old, new = tmp_path / "old", tmp_path / "new"
    with qdmod.Optimizer("ga", qdmod.tasks.Arm(dof=4), seed=1, lineage=False,
                         strategy_params=PARAMS) as opt:
        opt.run(60)
        second = opt.run(120)  # the same result again: the run is deterministic
    mixed = 0
    for k in range(8):
        folder = tmp_path / f"kill-{k}"
        assert verify(folder, SAVED), k
        states = {name: "old" if (folder / name).read_bytes() == (old / name).read_bytes()
                  else "new" if (folder / name).read_bytes() == (new / name).read_bytes()
                  else "other" for name in SAVED}
        assert "other" not in states.values(), (k, states)
        mixed += len(set(states.values())) > 1
        manifest = read_manifest(folder)
        assert manifest is not None and bool(manifest.pending) == (0 < k < 7), k
        load_run(folder)
        # Saving again (as the resumed run does) removes the killed save's temporary
        # files and leaves every file new and a manifest with nothing pending.
        second.save(folder)
        assert sorted(p.name for p in folder.iterdir()) == sorted([*SAVED, MANIFEST_NAME])
        assert all((folder / n).read_bytes() == (new / n).read_bytes() for n in SAVED
                   if n != "metrics.csv")  # metrics hold wall-clock times
        assert not read_manifest(folder).pending and verify(folder, SAVED)
    assert mixed == 4  # the kills between the renames of the five files


def test_a_checkpoint_changed_consistently_still_fails_its_own_sha256(finished: Path,
                                                                      tmp_path: Path) -> None:
    """A rewritten npz (valid zip, good CRCs) with one value changed: only the SHA-256
    it holds tells; resume falls back to the previous checkpoint with a warning."""
    import numpy as np

    from qdmod.run.checkpoint_format import CheckpointError, read_checkpoint

    copy = shutil.copytree(finished, tmp_path / "copy")
    latest = copy / "checkpoint.npz"
    with np.load(latest, allow_pickle=False) as npz:
        members = {name: npz[name].copy() for name in npz.files}
    assert "sha256" in members
    document = json.loads(members["state"].tobytes())
    document["evaluations"] += 1
    members["state"] = np.frombuffer(json.dumps(document).encode(), dtype=np.uint8)
    with open(latest, "wb") as f:
        np.savez(f, **members)
    with pytest.raises(CheckpointError, match=r"checkpoint\.npz is corrupt or unreadable: "
                                              r"it does not match its SHA-256"):
        read_checkpoint(latest, fall_back=False)
    with pytest.warns(RuntimeWarning, match=r"does not match its SHA-256.*; resuming from the "
                                            r"previous checkpoint"):
        with qdmod.Optimizer.resume(copy) as opt:
            assert opt.evaluations == 80  # the checkpoint before the last (every 2 batches)
