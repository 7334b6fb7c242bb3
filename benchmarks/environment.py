"""The conditions of a performance run: package versions and the machine."""

from __future__ import annotations

import os
import platform
import time
from importlib import metadata

#: Distributions whose versions the header records.
PACKAGES = ("qdmod", "pybullet", "ribs", "numpy", "pandas")


def package_version(name: str) -> str:
    """The installed version of distribution ``name``, or "not installed".

    Parameters
    ----------
    name : str

    Returns
    -------
    str
    """
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity where the OS tells it).

    Returns
    -------
    int
    """
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every OS
        return os.cpu_count() or 1


def environment_line(sizes: str) -> str:
    """One line naming the versions, the machine and when the suite ran.

    Parameters
    ----------
    sizes : str
        The sizes the suite ran at, e.g. "quick sizes".

    Returns
    -------
    str
        E.g. ``qdmod bench perf (quick sizes), 2025-01-31 12:00: qdmod 0.1.0, ...;
        Python 3.12.3; 2 CPUs (2 usable), x86_64 Linux, load average 1.52``.
    """
    versions = ", ".join(f"{name} {package_version(name)}" for name in PACKAGES)
    machine = (f"{os.cpu_count()} CPUs ({usable_cpus()} usable), {platform.machine()} "
               f"{platform.system()}")
    if hasattr(os, "getloadavg"):
        machine += f", load average {os.getloadavg()[0]:.2f}"
    return (f"qdmod bench perf ({sizes}), {time.strftime('%Y-%m-%d %H:%M')}: {versions}; "
            f"Python {platform.python_version()}; {machine}")
