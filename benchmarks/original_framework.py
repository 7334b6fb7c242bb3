"""The same robots in the original framework: gym-rem, qdmod PyBullet and qdmod MuJoCo.

Issue 28, item 5. Seeded random qdmod robots, ``--robots`` per size band (*realised*
module/servo counts 2/1, 5/2, 10/5 and 20/10 by default), are timed in three engines,
interleaved robot by robot and round by round (the order of the three rotates) so that
a loaded machine slows all three alike:

* ``original``: the original framework of the paper, nordmoen/gym-rem, in its own
  environment (``benchmarks/original_env.sh``: Python 3.11, gym 0.17.3, numpy < 2,
  pybullet), driven by ``benchmarks/original_framework_worker.py``, which imports no
  qdmod: it converts each qdmod genome into gym-rem's module classes (faces, quarter
  turns, controllers: see its docstring for every mapping choice and what cannot be
  mapped exactly), builds it with gym-rem's ``reset`` and runs 2 + 20 s of 1/240 s
  steps through ``env.step``, the controller targets computed in Python every step;
* ``qdmod-pybullet``: ``Locomotion(engine="pybullet").simulate(genome)`` under qdmod's
  default physics;
* ``qdmod-mujoco``: ``Locomotion(engine="mujoco").simulate(genome)`` under qdmod's
  default MuJoCo settings.

Each evaluation is timed whole (build, steps, removal: qdmod's ``info["wall_time"]``,
the original's ``reset`` and step loop) and reported as µs per 1/240 s step, Python
included. The robots (:func:`band_robots`): ``MorphologyRepresentation().random_one``
trees drawn from the seeded stream ``[seed, modules, servos]`` until ``--robots`` of
them realise exactly the band's counts, each cut down to its realised modules (the
modules qdmod builds, so that the original framework's different overlap test cannot
build modules qdmod drops). They are written to ``robots.jsonl`` (one line per robot,
its genome in qdmod's JSON form, :func:`qdmod.robots.encoding.to_json`).

Written to ``--out``: ``robots.jsonl``, one CSV per engine (``original.csv``,
``qdmod-pybullet.csv``, ``qdmod-mujoco.csv``: a row per robot and round) and
``summary.md``, the side-by-side tables (per band: medians over the robots of each
robot's fastest round; ratios are medians of the per-robot ratios), in wall time and
in the evaluating process's CPU time (``time.process_time``, which a loaded machine
disturbs less), the load average during the run, both environments and the command.

Usage (qdmod's environment; the original's is built first with
``bash benchmarks/original_env.sh``)::

    python -m benchmarks.original_framework [--robots 5] [--rounds 2]
        [--bands 2/1 5/2 10/5 20/10] [--seed 0] [--sim-seconds 20] [--warmup-seconds 2]
        [--servo-sides shape] [--original-python /work/orig-env/venv/bin/python]
        [--out benchmarks/results/original-framework]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Sequence
from importlib.metadata import version
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd

from qdmod.robots.encoding import from_dict, to_json
from qdmod.robots.geometry import realise
from qdmod.robots.locomotion import Locomotion
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.operators import MorphologyRepresentation

#: The default size bands: realised "modules/servos".
BANDS = ("2/1", "5/2", "10/5", "20/10")
#: The engines, in the order of the first robot of the first round.
ENGINES = ("original", "qdmod-pybullet", "qdmod-mujoco")
#: The original framework's Python (``benchmarks/original_env.sh``).
ORIGINAL_PYTHON = "/work/orig-env/venv/bin/python"
#: The worker script run by :data:`ORIGINAL_PYTHON`.
WORKER = Path(__file__).with_name("original_framework_worker.py")
#: Where the committed results are.
RESULTS = Path(__file__).parent / "results" / "original-framework"
#: Most ``random_one`` draws for one band's robots before giving up.
MAX_DRAWS = 2_000_000


def parse_band(band: str) -> tuple[int, int]:
    """``"10/5"`` -> ``(10, 5)``: realised modules (root included) and servos.

    Raises
    ------
    ValueError
        Unless ``0 <= servos < modules <= 20``.
    """
    try:
        modules, servos = (int(v) for v in band.split("/"))
    except ValueError:
        raise ValueError(f"a band is 'modules/servos', e.g. '10/5', got {band!r}") from None
    if not 0 <= servos < modules <= 20:
        raise ValueError(f"band {band!r}: need 0 <= servos < modules <= 20")
    return modules, servos


def realised_part(genome: Morphology) -> Morphology:
    """The tree of the modules qdmod realises of ``genome`` (the others removed).

    The same modules at the same faces with the same rotations and controllers, so it
    realises exactly as ``genome`` does, with nothing unrealised.
    """
    nodes: list[Module] = []
    for placed in realise(genome).modules:
        node = Module(placed.kind, placed.module.rotation, placed.module.controller)
        if placed.parent is not None and placed.face is not None:
            nodes[placed.parent].children[placed.face] = node
        nodes.append(node)
    return Morphology(nodes[0])


def band_robots(band: str, robots: int, seed: int = 0,
                max_draws: int = MAX_DRAWS) -> list[dict[str, Any]]:
    """``robots`` random robots realising exactly the band's counts.

    ``MorphologyRepresentation().random_one`` draws from
    ``numpy.random.default_rng([seed, modules, servos])`` until ``robots`` trees realise
    ``modules`` modules of which ``servos`` are servos; each is kept cut down to its
    realised modules (:func:`realised_part`). A tree whose genome has fewer Rects or
    fewer servos than the band is skipped before it is realised (it cannot realise the
    band), which changes only the cost of the search.

    Parameters
    ----------
    band : str
        ``"modules/servos"``.
    robots : int
        How many.
    seed : int
        Seed of the band's stream.
    max_draws : int
        Draws before giving up.

    Returns
    -------
    list of dict
        One record per robot: ``robot`` (``"10/5-0"``), ``band``, ``index``,
        ``draw`` (its draw number in the stream, from 0), ``genome_modules`` (the size
        of the drawn tree) and ``genome``, the realised tree as a qdmod JSON document.

    Raises
    ------
    RuntimeError
        If ``max_draws`` draws do not give ``robots`` robots.
    """
    modules, servos = parse_band(band)
    want = (modules - servos, servos)
    rng = np.random.default_rng([seed, modules, servos])
    representation = MorphologyRepresentation()
    out: list[dict[str, Any]] = []
    for draw in range(max_draws):
        if len(out) == robots:
            return out
        genome = representation.random_one(rng)
        rects, servo_genes = genome.counts()
        if rects < want[0] or servo_genes < want[1]:
            continue
        if realise(genome).counts != want:
            continue
        part = realised_part(genome)
        out.append({"robot": f"{band}-{len(out)}", "band": band, "index": len(out),
                    "draw": draw, "genome_modules": genome.size(),
                    "genome": json.loads(to_json(part))})
    if len(out) == robots:
        return out
    raise RuntimeError(f"band {band}: {len(out)} of {robots} robots in {max_draws} draws")


def draw_robots(bands: Sequence[str], robots: int, seed: int = 0) -> list[dict[str, Any]]:
    """:func:`band_robots` of every band, in the order given."""
    return [r for band in bands for r in band_robots(band, robots, seed)]


def write_robots(records: Sequence[dict[str, Any]], path: Path) -> None:
    """One JSON line per robot record (see :func:`band_robots`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as out:
        for record in records:
            out.write(json.dumps(record) + "\n")


def read_robots(path: Path) -> list[dict[str, Any]]:
    """The records of a ``robots.jsonl``."""
    with open(path) as lines:
        return [json.loads(line) for line in lines if line.strip()]


def genome_of(record: dict[str, Any]) -> Morphology:
    """The qdmod genome of a robot record."""
    return from_dict(record["genome"])


class OriginalWorker:
    """The worker process in the original framework's environment (JSON lines).

    Parameters
    ----------
    python : str
        The original environment's Python.
    """

    def __init__(self, python: str = ORIGINAL_PYTHON) -> None:
        if not os.path.exists(python):
            raise FileNotFoundError(f"{python}: build the original framework's environment "
                                    f"first (bash benchmarks/original_env.sh)")
        self.process = subprocess.Popen(
            [python, str(WORKER), "--serve"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True, cwd=str(WORKER.parent))

    def request(self, request: dict[str, Any]) -> Any:
        """Sends one request and returns its result.

        Raises
        ------
        RuntimeError
            If the worker reports an error or stops.
        """
        stdin, stdout = self._pipes()
        stdin.write(json.dumps(request) + "\n")
        stdin.flush()
        line = stdout.readline()
        if not line:
            raise RuntimeError(f"the original framework's worker stopped "
                               f"(exit code {self.process.poll()})")
        reply = json.loads(line)
        if not reply["ok"]:
            raise RuntimeError(f"original framework: {reply['error']}")
        return reply["result"]

    def _pipes(self) -> tuple[IO[str], IO[str]]:
        assert self.process.stdin is not None and self.process.stdout is not None
        return self.process.stdin, self.process.stdout

    def close(self) -> None:
        """Ends the worker (end of input), waiting for it."""
        stdin, _ = self._pipes()
        stdin.close()
        self.process.wait(timeout=60)


class Engines:
    """The three engines, each kept for every evaluation.

    Parameters
    ----------
    sim_seconds, warmup_seconds : float
        Measured and warm-up durations (s).
    servo_sides : {"shape", "axis"}
        The original's servo conversion (``original_framework_worker.convert``).
    original_python : str
        The original environment's Python.
    engines : sequence of str
        Which of :data:`ENGINES`.
    """

    def __init__(self, sim_seconds: float = 20.0, warmup_seconds: float = 2.0,
                 servo_sides: str = "shape", original_python: str = ORIGINAL_PYTHON,
                 engines: Sequence[str] = ENGINES) -> None:
        unknown = sorted(set(engines) - set(ENGINES))
        if unknown:
            raise ValueError(f"unknown engines {unknown} (valid: {', '.join(ENGINES)})")
        self.names = tuple(e for e in ENGINES if e in engines)
        self.sim_seconds, self.warmup_seconds = sim_seconds, warmup_seconds
        self.servo_sides = servo_sides
        self.worker = OriginalWorker(original_python) if "original" in self.names else None
        self.tasks = {name: Locomotion(sim_seconds=sim_seconds, warmup_seconds=warmup_seconds,
                                       engine=name.removeprefix("qdmod-"))
                      for name in self.names if name != "original"}

    def environment(self) -> dict[str, dict[str, str]]:
        """Versions of both environments."""
        import mujoco
        import pybullet

        ours = {"python": platform.python_version(), "numpy": np.__version__,
                "pybullet": version("pybullet"),
                "pybullet_api": str(pybullet.getAPIVersion()),
                "mujoco": mujoco.__version__, "qdmod_commit": _git_commit()}
        out = {"qdmod": ours}
        if self.worker is not None:
            out["original"] = self.worker.request({"cmd": "environment"})
        return out

    def evaluate(self, engine: str, record: dict[str, Any]) -> dict[str, Any]:
        """One evaluation of a robot in ``engine``: a CSV row (without round and order)."""
        row: dict[str, Any] = {"robot": record["robot"], "band": record["band"],
                               "engine": engine}
        if engine == "original":
            assert self.worker is not None
            result = self.worker.request({
                "cmd": "evaluate", "genome": record["genome"], "sim_seconds": self.sim_seconds,
                "warmup_seconds": self.warmup_seconds, "servo_sides": self.servo_sides})
            row.update(result)
            return row
        genome = genome_of(record)
        start, cpu_start = time.perf_counter(), time.process_time()
        simulated = self.tasks[engine].simulate(genome)
        cpu = time.process_time() - cpu_start
        outer = time.perf_counter() - start
        steps, wall = simulated.info["steps"], simulated.info["wall_time"]
        rects, servos = simulated.descriptors
        row.update({"modules": rects + servos, "servos": servos, "steps": steps,
                    "wall_time": wall, "outer_wall_time": outer,
                    "us_per_step": 1e6 * wall / max(steps, 1),
                    "cpu_time": cpu, "cpu_us_per_step": 1e6 * cpu / max(steps, 1),
                    "fitness": simulated.fitness, "status": simulated.status})
        return row

    def close(self) -> None:
        """Ends the worker and the qdmod worlds."""
        if self.worker is not None:
            self.worker.close()
        for task in self.tasks.values():
            task.close()


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def engine_order(names: Sequence[str], robot: int, round_: int) -> list[str]:
    """The engines in the order robot ``robot`` of round ``round_`` runs them (rotated)."""
    shift = (robot + round_) % len(names)
    return [*names[shift:], *names[:shift]]


def run_rounds(engines: Engines, records: Sequence[dict[str, Any]], rounds: int,
               progress: IO[str] | None = None) -> tuple[pd.DataFrame, list[dict[str, Any]]]:
    """Every robot in every engine, ``rounds`` times, interleaved.

    Before the first round every engine evaluates the first robot once, untimed (first
    uses: the original's environment, qdmod's worlds, caches).

    Returns
    -------
    rows : pandas.DataFrame
        One row per robot, engine and round (``round``, ``order``: its place among the
        robot's engines in that round).
    loads : list of dict
        ``os.getloadavg()`` at the start and end of each round.
    """
    for engine in engines.names:
        engines.evaluate(engine, records[0])
    rows, loads = [], []
    for r in range(rounds):
        loads.append({"round": r, "when": "start", "load": os.getloadavg()})
        for i, record in enumerate(records):
            for place, engine in enumerate(engine_order(engines.names, i, r)):
                row = engines.evaluate(engine, record)
                rows.append({"round": r, "order": place, **row})
                if progress is not None:
                    print(f"round {r} {record['robot']:>8} {engine:>15}: "
                          f"{row['us_per_step']:8.1f} µs/step, {row['modules']} modules",
                          file=progress, flush=True)
        loads.append({"round": r, "when": "end", "load": os.getloadavg()})
    return pd.DataFrame(rows), loads


PAIRS = (("original", "qdmod-pybullet"), ("original", "qdmod-mujoco"),
         ("qdmod-pybullet", "qdmod-mujoco"))


def summary_table(rows: pd.DataFrame, value: str = "us_per_step") -> pd.DataFrame:
    """Per band: each engine's µs/step (``value``: wall or CPU) and the ratios.

    Each robot counts with its fastest round per engine; a band's figure is the median
    over its robots; ratios are medians of the per-robot ratios of those fastest rounds.
    """
    fastest = rows.groupby(["band", "robot", "engine"], sort=False)[value].min()
    wide = fastest.unstack("engine")
    out = []
    for band in dict.fromkeys(rows["band"]):
        w = wide.loc[band]
        row: dict[str, Any] = {"band": band, "robots": len(w)}
        engines = [e for e in ENGINES if e in w.columns]
        for e in engines:
            row[e] = float(w[e].median())
        for a, b in PAIRS:
            if a in engines and b in engines:
                row[f"{a} / {b}"] = float((w[a] / w[b]).median())
        out.append(row)
    return pd.DataFrame(out)


def facts_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Per band: wall time per evaluation, the original's drops, fitness, round spread.

    ``s/eval``: median over the robots of each robot's fastest round; ``drops``: robots
    the original built with fewer modules than qdmod, and how many modules in all;
    ``fitness``: median (m) of every evaluation, not comparable across frameworks;
    ``spread``: median over robots and engines of the ratio of a robot's slowest to its
    fastest round (wall time), a measure of the load's noise.
    """
    fastest = rows.groupby(["band", "robot", "engine"], sort=False).agg(
        wall=("wall_time", "min"), slow=("wall_time", "max"), modules=("modules", "first"),
        fitness=("fitness", "median")).reset_index()
    out = []
    for band, part in fastest.groupby("band", sort=False):
        w = part.pivot(index="robot", columns="engine")
        row: dict[str, Any] = {"band": band}
        engines = [e for e in ENGINES if ("wall", e) in w.columns]
        for e in engines:
            row[f"{e} s/eval"] = float(w[("wall", e)].median())
        if "original" in engines and "qdmod-pybullet" in engines:
            dropped = w[("modules", "qdmod-pybullet")] - w[("modules", "original")]
            row["original drops"] = (f"{int((dropped > 0).sum())} robots, "
                                     f"{int(dropped.sum())} modules")
        for e in engines:
            row[f"{e} fitness"] = float(w[("fitness", e)].median())
        row["spread"] = float((part["slow"] / part["wall"]).median())
        out.append(row)
    return pd.DataFrame(out)


def markdown_table(table: pd.DataFrame) -> str:
    """The summary table as Markdown (numbers to 3 significant figures)."""
    def cell(v: Any) -> str:
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(table.columns) + " |",
             "|" + "---|" * len(table.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |"
              for row in table.itertuples(index=False)]
    return "\n".join(lines)


def summary_markdown(rows: pd.DataFrame, loads: list[dict[str, Any]],
                     environment: dict[str, dict[str, str]], command: str,
                     seconds: float) -> str:
    """``summary.md``: the tables, the load average, the environments, the command."""
    load_lines = [f"- round {x['round']} {x['when']}: "
                  + ", ".join(f"{v:.2f}" for v in x["load"]) for x in loads]
    env_lines = [f"- {name}: " + ", ".join(f"{k} {v}" for k, v in env.items())
                 for name, env in environment.items()]
    return "\n".join([
        "# The same robots in the original framework (generated)", "",
        "µs per 1/240 s step of a whole 2 + 20 s evaluation (build included), Python "
        "included; per band the median over its robots of each robot's fastest round; "
        "ratios are medians of per-robot ratios.", "",
        "Wall time:", "", markdown_table(summary_table(rows, "us_per_step")), "",
        "CPU time of the evaluating process (less sensitive to a loaded machine):", "",
        markdown_table(summary_table(rows, "cpu_us_per_step")), "",
        "Per evaluation (s, fastest round, median over robots), modules the original "
        "drops, fitness (m, median; not comparable across frameworks: README.md) and "
        "the slowest / fastest round ratio:", "",
        markdown_table(facts_table(rows)), "",
        f"Load average (1, 5, 15 min) during the run ({seconds / 60:.1f} min, 2 cores):", "",
        *load_lines, "", "Environments:", "", *env_lines, "",
        "Command:", "", f"    {command}", ""])


def main(argv: Sequence[str] | None = None) -> int:
    """Draws the robots, times the three engines, writes the CSVs and the summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=5, help="robots per band")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--bands", nargs="+", default=list(BANDS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--warmup-seconds", type=float, default=2.0)
    parser.add_argument("--servo-sides", choices=("shape", "axis"), default="shape")
    parser.add_argument("--engines", nargs="+", default=list(ENGINES), choices=ENGINES)
    parser.add_argument("--original-python", default=ORIGINAL_PYTHON)
    parser.add_argument("--robots-file", type=Path,
                        help="time these robots (a robots.jsonl) instead of drawing")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    for band in args.bands:
        parse_band(band)
    started = time.perf_counter()
    if args.robots_file is not None:
        records = read_robots(args.robots_file)
    else:
        records = draw_robots(args.bands, args.robots, args.seed)
        print(f"drew {len(records)} robots in {time.perf_counter() - started:.0f} s",
              file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    write_robots(records, args.out / "robots.jsonl")
    engines = Engines(args.sim_seconds, args.warmup_seconds, args.servo_sides,
                      args.original_python, args.engines)
    try:
        environment = engines.environment()
        timed = time.perf_counter()
        rows, loads = run_rounds(engines, records, args.rounds, sys.stderr)
        seconds = time.perf_counter() - timed
    finally:
        engines.close()
    for engine, part in rows.groupby("engine", sort=False):
        part.dropna(axis=1, how="all").to_csv(args.out / f"{engine}.csv", index=False)
    command = "python -m benchmarks.original_framework " + " ".join(
        sys.argv[1:] if argv is None else argv)
    (args.out / "summary.md").write_text(summary_markdown(rows, loads, environment,
                                                          command, seconds))
    with pd.option_context("display.width", 250, "display.max_columns", 30,
                           "display.float_format", "{:.3g}".format):
        for value in ("us_per_step", "cpu_us_per_step"):
            print(summary_table(rows, value).to_string(index=False))
        print(facts_table(rows).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
