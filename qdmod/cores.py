"""The CPU cores a run may use; the warning, and the command line's refusal, of more workers.

A library caller asking for more local worker processes than :func:`usable_cores` gets
a warning (:func:`warn_if_more_workers_than_cores`). The command line refuses them: its
``--workers`` takes ``auto`` (the usable cores) or a count up to them
(:func:`workers_argument`, :func:`workers_problem`).
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

__all__ = ["AUTO_WORKERS", "add_workers_option", "check_workers_option", "usable_cores",
           "warn_if_more_workers_than_cores", "workers_argument", "workers_problem"]

#: ``--workers auto``: as many local worker processes as :func:`usable_cores`.
AUTO_WORKERS = "auto"

#: qdmod's own source folder: the warning points at the first caller outside it.
_PACKAGE = str(Path(__file__).resolve().parent) + os.sep


def usable_cores() -> int:
    """The number of CPU cores this process may run on.

    Its CPU affinity (``os.sched_getaffinity(0)``: what ``taskset``, cgroups' cpusets and
    batch schedulers leave it) where the system has one, else ``os.cpu_count()``, and 1
    if neither is known.
    """
    if hasattr(os, "sched_getaffinity"):
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except OSError:
            pass
    return os.cpu_count() or 1


def _outside_stacklevel() -> int:
    """The ``stacklevel`` of the first frame outside qdmod, seen from the caller's caller."""
    frame = sys._getframe(2)
    level = 2
    while frame.f_back is not None and str(Path(frame.f_code.co_filename).resolve()) \
            .startswith(_PACKAGE):
        frame = frame.f_back
        level += 1
    return level


def warn_if_more_workers_than_cores(workers: int) -> None:
    """Warns (``UserWarning``) if ``workers`` local processes exceed :func:`usable_cores`.

    More worker processes than cores do not refuse to run, but only compete for the
    cores: each batch takes longer than with as many workers as cores. The warning
    points at the first caller outside qdmod, so a script's line shows it once.
    """
    cores = usable_cores()
    if workers > cores:
        warnings.warn(f"workers={workers} is more than the {cores} CPU core(s) this process "
                      f"can use: the extra worker processes only compete for them and slow "
                      f"the run down; use workers={cores} or fewer", UserWarning,
                      stacklevel=_outside_stacklevel())


def workers_argument(text: str) -> int:
    """An argparse ``type=`` for ``--workers``: ``auto`` or a positive integer.

    ``auto`` is :func:`usable_cores`. The upper bound depends on other options (with a
    Dask scheduler the count is only a hint), so it is checked after parsing, by
    :func:`workers_problem`.

    Raises
    ------
    argparse.ArgumentTypeError
        ``text`` is neither ``auto`` nor an integer >= 1 (argparse's usage error).
    """
    import argparse

    if text.strip().lower() == AUTO_WORKERS:
        return usable_cores()
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < 1:
        raise argparse.ArgumentTypeError(
            f"expected a positive integer or {AUTO_WORKERS!r} (the {usable_cores()} CPU "
            f"core(s) this process can use), got {text!r}")
    return value


def workers_problem(workers: int, option: str = "--workers") -> str | None:
    """Why ``workers`` local worker processes are refused, or None if they are not.

    More than :func:`usable_cores` is refused: the extra processes only compete for the
    cores (issue 16 measured a run 13 times slower with 64 workers on 2 cores), and a
    mistyped count (10 000) would start a process per chunk of the first batch.

    Parameters
    ----------
    workers : int
        The number of local worker processes asked for.
    option : str
        The option the message names.
    """
    cores = usable_cores()
    if workers <= cores:
        return None
    return (f"argument {option}: {workers} local worker processes are more than the "
            f"{cores} CPU core(s) this process can use; give {option} {cores} or fewer, "
            f"or {option} {AUTO_WORKERS}")


#: The attribute of a parsed command line that holds the parser of a command whose
#: ``--workers`` counts local processes, to be checked by :func:`check_workers_option`.
_CHECKED = "local_workers_parser"


def add_workers_option(parser: argparse.ArgumentParser, help: str,
                       scheduler: bool = False) -> None:
    """Adds ``--workers`` (``auto`` or a count, default 1) to a command's parser.

    The count is checked after parsing by :func:`check_workers_option`: at most
    :func:`usable_cores`, unless the command evaluates on a Dask scheduler
    (``--scheduler``), where it is only a hint.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    help : str
        What the workers do; the help adds the bound and what ``auto`` means.
    scheduler : bool
        Whether the command has ``--scheduler`` (the help then says what the count is
        with one).
    """
    text = (f"{help}, at most the CPU cores this process can use ({usable_cores()} here; "
            f"'{AUTO_WORKERS}': all of them)")
    if scheduler:
        text += "; with --scheduler only a hint of the chunks per batch, not bounded"
    parser.add_argument("--workers", type=workers_argument, default=1, metavar="N",
                        help=text)
    parser.set_defaults(**{_CHECKED: parser})


def check_workers_option(args: argparse.Namespace) -> None:
    """A usage error (exit status 2) for more local ``--workers`` than usable cores.

    Only for a command whose ``--workers`` was added by :func:`add_workers_option`, whose
    parser reports the error, and not with a ``--scheduler`` (workers on a Dask cluster
    are not this machine's).
    """
    parser = getattr(args, _CHECKED, None)
    if parser is None or getattr(args, "scheduler", None) is not None:
        return
    problem = workers_problem(args.workers)
    if problem is not None:
        parser.error(problem)
