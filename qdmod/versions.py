"""The versions of qdmod and of the packages a run's results depend on, as a run records them.

They are recorded in ``config.json``'s ``versions``.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version

__all__ = ["RECORDED_PACKAGES", "__version__", "package_versions"]

#: qdmod's version, the one place it is written (``qdmod.__version__`` is this;
#: pyproject.toml reads it from here). Kept on the ground floor, so recording it
#: imports nothing of qdmod.
__version__ = "0.2.0.dev0"

#: The distributions whose versions a run records, qdmod's first; pybullet only when it
#: is installed (it comes with ``qdmod[robots]``).
RECORDED_PACKAGES: tuple[str, ...] = ("qdmod", "ribs", "pymoo", "deap", "numpy", "pandas",
                                      "pybullet")


def package_versions(packages: Iterable[str] = RECORDED_PACKAGES) -> dict[str, str]:
    """The installed version of each of ``packages``, in their order.

    Packages that are not installed (the optional ones of :mod:`qdmod.optional` without
    their extra) are left out. qdmod's own version is ``qdmod.__version__``, so it is
    right in a source checkout that is not installed too.

    Parameters
    ----------
    packages : iterable of str
        Distribution names, as pip names them (``"ribs"`` for pyribs).

    Returns
    -------
    dict of str to str
        Distribution name to version string.

    Raises
    ------
    TypeError
        If ``packages`` is a string or holds anything but non-empty strings.
    """
    if isinstance(packages, str | bytes) or not isinstance(packages, Iterable):
        raise TypeError(f"packages must be an iterable of distribution names, got {packages!r}")
    names = list(packages)
    for name in names:
        if not (isinstance(name, str) and name):
            raise TypeError(f"packages must hold distribution names, got {name!r}")
    return dict(_installed_versions(tuple(names)))


@lru_cache(maxsize=16)
def _installed_versions(names: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """:func:`package_versions`, looked up once per process.

    Reading a package's metadata takes a millisecond, and a run asks at its start and
    its end.
    """
    out: dict[str, str] = {}
    for name in names:
        if name == "qdmod":  # this source's version, not an installed copy's
            out[name] = __version__
            continue
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            continue
    return tuple(out.items())
