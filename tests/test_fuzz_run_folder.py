"""Fuzzing a run folder: every file, damaged four ways, under analyse, replay and resume.

Once per module, two small finished GA runs are made with ``qdmod run`` (checkpoints
every few batches, lineage on): a run of the arm task for ``qdmod analyse`` and
``qdmod resume --evaluations MORE``, and a run of the robot task for ``qdmod replay``
(which only replays robot runs; a few robots simulated for half a second). Then for
every file of the folder and each damage (truncated to half, one byte in the middle
flipped, deleted, emptied), a fresh copy is damaged and the command run in-process
through ``qdmod.cli.main``. Either it exits 0 with exactly the result it gives on the
pristine copy (the report; the resumed run's files and lineage; the replayed frames),
or it exits non-zero with one error line that names the damaged file and no traceback.
It never exits 0 with a different result.

``qdmod analyse`` runs with ``--no-figures``: the figures are drawn from the tables the
report is made of and read no file themselves, and drawing them takes 95 % of the time.
No file x damage pair is skipped.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from qdmod.cli import main
from qdmod.lineage import LineageStore

pytest.importorskip("pybullet")  # the robot run that replay replays

COMMON = ["--strategy", "ga", "--seed", "1", "--no-progress"]
ARM_RUN = ["run", *COMMON, "--task", "arm", "--dim", "4", "--evaluations", "200",
           "--batch-size", "20", "--init-size", "20", "--checkpoint-every", "3"]
ROBOT_RUN = ["run", *COMMON, "--task", "locomotion", "--sim-seconds", "0.5",
             "--warmup-seconds", "0", "--evaluations", "30", "--batch-size", "10",
             "--init-size", "10", "--checkpoint-every", "2"]
MORE = "260"  # resume's new budget: three more batches
#: Every file each run writes (checked against the folders made).
ARM_FILES = ("archive.csv", "checkpoint.npz", "checkpoint.previous.npz", "config.json",
             "lineage.sqlite", "manifest.json", "metrics.csv", "population.csv",
             "population_genomes.npy")
ROBOT_FILES = tuple(name.replace(".npy", ".jsonl") for name in ARM_FILES)


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit: the subtlest change of a byte
    path.write_bytes(bytes(data))


MUTATIONS: dict[str, Callable[[Path], None]] = {
    "truncate": truncate, "flip": flip, "delete": Path.unlink,
    "empty": lambda path: path.write_bytes(b""),
}


@dataclass
class Outcome:
    """What a command did: exit status, stderr and (on success) its comparable result."""

    code: int
    err: str
    result: Any = None


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``qdmod argv`` in this process: (exit status, stdout, stderr)."""
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's own errors
        code = exit_.code if isinstance(exit_.code, int) else 1
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def lineage_tables(path: Path) -> tuple[str, str]:
    with LineageStore(path, readonly=True) as store:
        return store.individuals().to_csv(), store.events().to_csv()


def analyse(folder: Path, work: Path, capsys) -> Outcome:
    report = work / "report"
    code, _, err = run_cli(["analyse", str(folder), "--out", str(report), "--no-figures"],
                           capsys)
    if code:
        return Outcome(code, err)
    ancestry = report / "ancestry.csv"  # not written when the lineage section is skipped
    return Outcome(code, err, ((report / "report.md").read_text(),
                               ancestry.read_text() if ancestry.exists() else None))


def resume(folder: Path, work: Path, capsys) -> Outcome:
    code, out, err = run_cli(["resume", str(folder), "--evaluations", MORE, "--no-progress"],
                             capsys)
    if code:
        return Outcome(code, err)
    files = {name: (folder / name).read_bytes() for name in
             ("archive.csv", "config.json", "population.csv", "population_genomes.npy")}
    metrics = pd.read_csv(folder / "metrics.csv").drop(columns="elapsed_s").to_csv()
    # the finish line's wall time ("260 evaluations in 1 s") is no part of the result
    out = re.sub(r"evaluations in [^;]+;", "evaluations in T;", out.replace(str(folder), "RUN"))
    return Outcome(code, err, (out, files, metrics, lineage_tables(folder / "lineage.sqlite")))


def replay(folder: Path, work: Path, capsys) -> Outcome:
    gif = work / "replay.gif"
    code, out, err = run_cli(["replay", str(folder), "--fps", "4", "--width", "48",
                              "--height", "36", "--out", str(gif)], capsys)
    if code:
        return Outcome(code, err)
    return Outcome(code, err, (out.replace(str(gif), "GIF"), gif.read_bytes()))


COMMANDS = {"analyse": (analyse, "arm"), "resume": (resume, "arm"),
            "replay": (replay, "robot")}
CASES = [(command, name, mutation)
         for command, (_, run) in COMMANDS.items()
         for name in (ARM_FILES if run == "arm" else ROBOT_FILES)
         for mutation in MUTATIONS]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The two finished runs, made by ``qdmod run``; nothing else has read them."""
    made = {}
    for kind, argv, files in (("arm", ARM_RUN, ARM_FILES), ("robot", ROBOT_RUN, ROBOT_FILES)):
        out = tmp_path_factory.mktemp(kind) / "run"
        assert main([*argv, "--out", str(out)]) == 0
        assert sorted(p.name for p in out.iterdir()) == sorted(files)
        made[kind] = out
    return made


_PRISTINE: dict[str, Outcome] = {}


def fresh_copy(source: Path, root: Path) -> Path:
    """A copy of ``source`` named like it (reports name runs by their folder)."""
    return shutil.copytree(source, root / "copy" / source.name)


def pristine(command: str, runs: dict[str, Path], root: Path, capsys) -> Outcome:
    """The command's outcome on an undamaged copy (computed once)."""
    if command not in _PRISTINE:
        act, run = COMMANDS[command]
        work = root / "pristine"
        work.mkdir()
        outcome = act(fresh_copy(runs[run], work), work, capsys)
        assert outcome.code == 0, outcome.err
        _PRISTINE[command] = outcome
    return _PRISTINE[command]


@pytest.mark.parametrize("command, name, mutation", CASES,
                         ids=[f"{c}-{n}-{m}" for c, n, m in CASES])
def test_a_damaged_file_gives_the_pristine_result_or_one_line_naming_it(
        command: str, name: str, mutation: str, runs: dict[str, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    expected = pristine(command, runs, tmp_path, capsys)
    act, run = COMMANDS[command]
    folder = fresh_copy(runs[run], tmp_path)
    MUTATIONS[mutation](folder / name)
    outcome = act(folder, tmp_path, capsys)
    assert "Traceback" not in outcome.err
    if outcome.code == 0:
        assert outcome.result == expected.result, f"exit 0 with a different result: {outcome}"
        return
    errors = [line for line in outcome.err.splitlines()
              if not line.startswith("qdmod: warning: ")]
    assert len(errors) == 1, outcome.err
    assert name in errors[0], f"the error does not name {name}: {errors[0]}"


def page_size(path: Path) -> int:
    """The page size of the SQLite file ``path`` (its header, bytes 16-17)."""
    size = int.from_bytes(path.read_bytes()[16:18], "big")
    return 65536 if size == 1 else size


def row_pages(path: Path) -> set[int] | None:
    """The pages (from 0) of ``path`` holding rows of ``batches`` or ``meta``.

    None if this SQLite has no ``dbstat`` table to tell.
    """
    import sqlite3

    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        rows = db.execute("SELECT pageno FROM dbstat WHERE name IN ('batches', 'meta') AND "
                          "pagetype IN ('leaf', 'overflow')").fetchall()
    except sqlite3.Error:
        return None
    finally:
        db.close()
    return {page - 1 for (page,) in rows}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_flipped_byte_in_any_page_of_the_lineage_is_noticed_or_harmless(
        command: str, runs: dict[str, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """One byte in the middle of the store may fall where no row is; the last byte of a
    page is where SQLite keeps the rows (cells fill a page from its end), so every page's
    last byte is flipped in turn: schema, meta, index, interior, leaf and overflow pages.
    Every flip in a page of batch or meta rows is noticed; any other is harmless."""
    expected = pristine(command, runs, tmp_path, capsys)
    act, run = COMMANDS[command]
    store = runs[run] / "lineage.sqlite"
    size = page_size(store)
    pages = store.stat().st_size // size
    must_notice = row_pages(fresh_copy(runs[run], tmp_path / "probe") / "lineage.sqlite")
    noticed = set()
    for page in range(pages):
        work = tmp_path / f"page-{page}"
        work.mkdir()
        folder = fresh_copy(runs[run], work)
        data = bytearray((folder / "lineage.sqlite").read_bytes())
        data[(page + 1) * size - 1] ^= 0x01
        (folder / "lineage.sqlite").write_bytes(bytes(data))
        outcome = act(folder, work, capsys)
        assert "Traceback" not in outcome.err
        if outcome.code == 0:
            assert outcome.result == expected.result, (page, outcome)
            continue
        errors = [line for line in outcome.err.splitlines()
                  if not line.startswith("qdmod: warning: ")]
        assert len(errors) == 1 and "lineage.sqlite" in errors[0], (page, outcome.err)
        noticed.add(page)
    assert len(noticed) >= 5, (noticed, pages)
    if must_notice is not None:
        assert must_notice <= noticed, (sorted(must_notice - noticed), pages)
