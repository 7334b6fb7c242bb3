"""The performance suite, ``qdmod bench perf`` (being written)."""

from __future__ import annotations

import argparse


def add_perf_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds the options of ``qdmod bench perf`` to ``parser``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``perf`` subcommand's parser.
    """


def run_perf(args: argparse.Namespace) -> int:
    """Runs ``qdmod bench perf``; returns the exit status.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        The exit status.
    """
    print("qdmod bench perf: not available yet")
    return 1
