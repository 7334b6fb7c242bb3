"""``qdmod bench``: the paper's experiments and the performance suite."""

from __future__ import annotations

import argparse
from typing import Any


def add_bench_command(subparsers: Any) -> argparse.ArgumentParser:
    """Adds ``qdmod bench paper``, ``compare`` and ``perf`` to the ``qdmod`` parser."""
    from qdmod.bench.ablation_report import add_compare_arguments
    from qdmod.bench.paper_cli import add_paper_arguments
    from qdmod.bench.perf import add_perf_arguments

    bench = subparsers.add_parser("bench", help="the benchmark suite")
    suites = bench.add_subparsers(dest="suite", required=True)
    add_paper_arguments(suites.add_parser(
        "paper", help="the paper's experiments at smoke, small or paper scale"))
    add_compare_arguments(suites.add_parser(
        "compare", help="which of the paper's findings depend on the ablated defects: "
                        "suites with and without --ablation side by side"))
    add_perf_arguments(suites.add_parser(
        "perf", help="the performance suite: prints a table of the library's costs"))
    return bench


def run_bench(args: argparse.Namespace) -> int:
    """Runs the suite named by ``args.suite``; returns the exit status."""
    if args.suite == "paper":
        from qdmod.bench.paper_cli import run_paper

        return run_paper(args)
    if args.suite == "compare":
        from qdmod.bench.ablation_report import run_compare

        return run_compare(args)
    from qdmod.bench.perf import run_perf

    return run_perf(args)
