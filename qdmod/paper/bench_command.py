"""``qdmod bench``: the paper's experiments and the performance suite.

The paper's experiments are this package; the performance suite is ``benchmarks/`` of
the source checkout.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

#: The source checkout this qdmod was installed from (editable), if it is one.
SOURCE_ROOT = Path(__file__).resolve().parents[2]


def performance_suite() -> ModuleType | None:
    """``benchmarks.suite`` of the source checkout qdmod runs from, or None without one.

    None if qdmod is installed without a source checkout: the suite is not part of the
    package.
    """
    if not (SOURCE_ROOT / "benchmarks" / "suite.py").is_file():
        return None
    if str(SOURCE_ROOT) not in sys.path:
        sys.path.insert(0, str(SOURCE_ROOT))
    suite = importlib.import_module("benchmarks.suite")
    if Path(suite.__file__ or "").resolve().parents[1] != SOURCE_ROOT:
        return None  # another package called "benchmarks" came first
    return suite


def add_bench_command(subparsers: Any) -> argparse.ArgumentParser:
    """Adds ``qdmod bench paper``, ``compare`` and ``perf`` to the ``qdmod`` parser."""
    from qdmod.paper.ablation_report import add_compare_arguments
    from qdmod.paper.cli import add_paper_arguments

    bench: argparse.ArgumentParser = subparsers.add_parser("bench", help="the benchmark suite")
    suites = bench.add_subparsers(dest="suite", required=True)
    add_paper_arguments(suites.add_parser(
        "paper", help="the paper's experiments at smoke, small or paper scale"))
    add_compare_arguments(suites.add_parser(
        "compare", help="which of the paper's findings depend on the ablated defects: "
                        "suites with and without --ablation side by side"))
    help_text = "the performance suite: prints a table of the library's costs (needs a " \
                "source checkout)"
    suite = performance_suite()
    if suite is None:
        # Without the suite its options are unknown: take every word as a positional
        # (no prefix characters), so that run_bench can say what is missing.
        perf = suites.add_parser("perf", help=help_text, prefix_chars="\0", add_help=False)
        perf.add_argument("perf_args", nargs="*", help=argparse.SUPPRESS)
    else:
        suite.add_perf_arguments(suites.add_parser("perf", help=help_text))
    return bench


def run_bench(args: argparse.Namespace) -> int:
    """Runs the suite named by ``args.suite``; returns the exit status."""
    if args.suite == "paper":
        from qdmod.paper.cli import run_paper

        return run_paper(args)
    if args.suite == "compare":
        from qdmod.paper.ablation_report import run_compare

        return run_compare(args)
    suite = performance_suite()
    if suite is None:
        print(f"qdmod bench perf: the performance suite lives in benchmarks/ of a qdmod "
              f"source checkout, and this qdmod ({SOURCE_ROOT / 'qdmod'}) has none; clone "
              f"the repository and run `make bench` there", file=sys.stderr)
        return 1
    return int(suite.run_perf(args))
