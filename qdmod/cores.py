"""The CPU cores a run may use, and the warning when it asks for more worker processes."""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

__all__ = ["usable_cores", "warn_if_more_workers_than_cores"]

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
