"""``qdmod bench perf``: runs the selected parts and prints one table of the library's costs."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.environment import environment_line
from benchmarks.measurement import Measurement
from benchmarks.parts import PARTS, parse_parts
from benchmarks.table import SUFFIXES, markdown, measurements_frame, write_table
from qdmod.checks import positive_int_argument


def _positive_seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


#: The size options: destination -> (flag, argparse keywords). Each applies to every
#: selected part that has a size of that name.
SIZE_OPTIONS: dict[str, tuple[str, dict[str, Any]]] = {
    "iterations": ("--iterations", {
        "type": positive_int_argument, "help": "sphere: iterations of 540 solutions"}),
    "robots": ("--robots", {
        "type": positive_int_argument,
        "help": "robot: random robots per size and terrain; physics: random robots "
                "audited; parallel: robots per batch"}),
    "sim_seconds": ("--sim-seconds", {
        "type": _positive_seconds,
        "help": "robot, physics, lineage, rerun, parallel: measured seconds of each "
                "evaluation (physics: of the evolved elites')"}),
    "evaluations": ("--evaluations", {
        "type": positive_int_argument,
        "help": "lineage, rerun: robots per run; physics: evaluations of the MAP-Elites "
                "run; ancestry: evaluations of the arm run; emitter: evaluations per "
                "emitter run"}),
    "still_robots": ("--still-robots", {
        "type": int,
        "help": "physics: seeded random robots held still for 40 s after settling "
                "(benchmarks/still_robots.py; 0: none)"}),
    "repeats": ("--repeats", {
        "type": positive_int_argument,
        "help": "every part: repeats (robot: each robot's best of this many)"}),
    "terrains": ("--terrains", {
        "nargs": "+", "choices": ("flat", "wall", "ripple"), "help": "robot: terrains"}),
    "cases": ("--cases", {
        "nargs": "+", "choices": ("2/1", "5/2", "10/5", "20/10"),
        "help": "robot: robots realising MODULES/SERVOS modules and servos"}),
}


def _parts(text: str) -> list[str]:
    """The argparse type of ``--only``."""
    try:
        return parse_parts(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _out_path(text: str) -> Path:
    """The argparse type of ``--out``: a .csv or .md path."""
    path = Path(text)
    if path.suffix.lower() not in SUFFIXES:
        raise argparse.ArgumentTypeError(f"expected FILE.csv or FILE.md, got {text!r}")
    return path


def add_perf_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the options of ``qdmod bench perf`` to ``parser``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``perf`` subcommand's parser.
    """
    parts = "; ".join(f"{part.name}: {part.summary}" for part in PARTS.values())
    parser.description = ("Runs the performance benchmarks and prints one table: part, "
                          "measurement (with its conditions), value, unit, target, "
                          f"value / target and whether it is met. Parts: {parts}.")
    parser.add_argument("--quick", action="store_true",
                        help="small sizes: the whole suite in about 2-3 minutes on 2 cores "
                             "(default: the sizes of the scripts in benchmarks/)")
    parser.add_argument("--only", type=_parts, default=list(PARTS), metavar="PARTS",
                        help=f"comma-separated parts to run (default: all of "
                             f"{','.join(PARTS)})")
    parser.add_argument("--out", type=_out_path, default=None, metavar="FILE",
                        help="also write the table to FILE.csv or FILE.md")
    sizes = parser.add_argument_group(
        "sizes", "override single sizes of --quick or of the defaults")
    for dest, (flag, kwargs) in SIZE_OPTIONS.items():
        sizes.add_argument(flag, dest=dest, default=None, **kwargs)


def run_parts(names: list[str], quick: bool, overrides: dict[str, Any]
              ) -> tuple[list[Measurement], list[str]]:
    """Runs the named parts one after the other, reporting progress on stderr.

    A part that fails is reported and skipped.

    Parameters
    ----------
    names : list of str
        Keys of :data:`benchmarks.parts.PARTS`.
    quick : bool
        Run at the quick sizes.
    overrides : dict
        Sizes given on the command line (None: not given).

    Returns
    -------
    tuple
        ``(measurements, names of the parts that failed)``.
    """
    measurements, failed = [], []
    for name in names:
        part = PARTS[name]
        sizes = part.sizes(quick, overrides)
        shown = ", ".join(f"{k} {v}" for k, v in sizes.items())
        print(f"qdmod bench perf: {name} ({shown}) ...", file=sys.stderr, flush=True)
        start = time.perf_counter()
        try:
            rows = part.measure(sizes)
        except Exception as exc:  # one broken part must not lose the others' figures
            print(f"qdmod bench perf: {name} failed: {type(exc).__name__}: {exc}",
                  file=sys.stderr, flush=True)
            failed.append(name)
            continue
        measurements.extend(rows)
        print(f"qdmod bench perf: {name} done in {time.perf_counter() - start:.1f} s",
              file=sys.stderr, flush=True)
    return measurements, failed


def run_perf(args: argparse.Namespace) -> int:
    """Runs ``qdmod bench perf``: the selected parts, then prints the table.

    Parameters
    ----------
    args : argparse.Namespace
        The options of :func:`add_perf_arguments`.

    Returns
    -------
    int
        0, or 1 when a part failed (the table then holds the other parts).
    """
    header = environment_line("quick sizes" if args.quick else "default sizes")
    overrides = {dest: getattr(args, dest) for dest in SIZE_OPTIONS}
    measurements, failed = run_parts(args.only, args.quick, overrides)
    frame = measurements_frame(measurements)
    judged = frame["within_target"].dropna()
    print(header)
    print()
    print(markdown(frame))
    print()
    print(f"{int(judged.sum())} of {len(judged)} targets met"
          + (f"; failed parts: {', '.join(failed)}" if failed else ""))
    if args.out is not None:
        print(f"table written to {write_table(frame, args.out, header)}")
    return 1 if failed else 0
