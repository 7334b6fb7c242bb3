"""qdmod's optional dependencies, and the one way qdmod imports them.

``pip install qdmod`` installs what every run needs (numpy, scipy, pandas, pyribs,
pymoo, DEAP, gymnasium, tqdm). The rest comes with an extra (:data:`EXTRAS`):

- ``qdmod[robots]``, pybullet (and pillow, for ``qdmod replay``'s GIFs): the
  modular-robot benchmark (the simulation, ``qdmod.robots.Locomotion``,
  ``qdmod replay``, ``qdmod audit``, ``qdmod bench paper``);
- ``qdmod[mujoco]``, mujoco: the benchmark's second physics engine
  (``Locomotion(engine="mujoco")``, ``qdmod run --engine mujoco``; with ``qdmod[robots]``,
  whose robot geometry it shares);
- ``qdmod[rerun]``, rerun-sdk: the Rerun viewer (``qdmod.viewer``, ``qdmod run --rerun``);
- ``qdmod[dask]``, dask[distributed]: evaluating on a Dask cluster (``--scheduler``);
- ``qdmod[analysis]``, statsmodels and matplotlib: ``qdmod.analysis`` (statistics,
  figures, ``qdmod analyse``) and the paper's report;
- ``qdmod[all]``: all of them (``qdmod[dev]`` adds the test and documentation tools).

Every place in qdmod that imports one of them does it through :func:`require` or
:func:`optional_import`, so a missing one is a :class:`MissingDependencyError` (an
``ImportError`` and a :class:`~qdmod.errors.QdmodError`) naming the extra to install::

    the modular-robot benchmark needs pybullet: pip install 'qdmod[robots]'

Importing pybullet through them also drops the ``pybullet build time: ...`` line that
pybullet's C module prints (on standard error) when it loads (:data:`BANNERS`); anything
else printed meanwhile is passed on.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from types import ModuleType
from typing import IO

from qdmod.errors import MissingDependencyError

__all__ = ["BANNERS", "EXTRAS", "MissingDependencyError", "missing_dependency", "optional_import",
           "require"]

#: qdmod's extras, each with the distributions it installs (as pip names them).
EXTRAS: dict[str, tuple[str, ...]] = {
    "robots": ("pybullet", "pillow"),
    "mujoco": ("mujoco",),
    "rerun": ("rerun-sdk",),
    "dask": ("dask[distributed]",),
    "analysis": ("statsmodels", "matplotlib"),
}
EXTRAS["all"] = tuple(package for packages in EXTRAS.values() for package in packages)

#: The distribution that provides each optional top-level module, where the names differ.
_DISTRIBUTIONS = {"rerun": "rerun-sdk", "dask": "dask[distributed]",
                  "distributed": "dask[distributed]", "PIL": "pillow"}


#: The line that an optional module prints (on standard output or error) as it is first
#: imported, by its top-level name: :func:`optional_import` drops it (only it).
BANNERS: dict[str, bytes] = {"pybullet": b"pybullet build time: "}


def _flush_c_streams() -> None:
    """Flushes C's ``stdout`` and ``stderr`` buffers (where a C module's output waits)."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to ask (not POSIX)
        pass


def _flush_python_streams() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed, or None
            pass


@contextmanager
def _without_banner(banner: bytes) -> Iterator[None]:
    """Standard output and error (file descriptors 1 and 2) minus the ``banner`` lines.

    The block writes into a temporary file in place of each descriptor; at its end each
    file's lines, but those starting with ``banner``, go to the real descriptor.
    """
    _flush_python_streams()
    _flush_c_streams()
    saved: list[tuple[int, int, IO[bytes]]] = []
    try:
        for fd in (1, 2):
            try:
                real = os.dup(fd)
            except OSError:  # the descriptor is closed: nothing to filter
                continue
            caught = tempfile.TemporaryFile()
            os.dup2(caught.fileno(), fd)
            saved.append((fd, real, caught))
        yield
    finally:
        _flush_python_streams()
        _flush_c_streams()
        for fd, real, written in saved:
            os.dup2(real, fd)
            os.close(real)
            written.seek(0)
            kept = b"".join(line for line in written if not line.startswith(banner))
            written.close()
            if kept:
                os.write(fd, kept)


def _distribution(module: str) -> str:
    top = module.partition(".")[0]
    return _DISTRIBUTIONS.get(top, top)


def _check(module: str, extra: str, purpose: str) -> None:
    if not (isinstance(module, str) and module):
        raise TypeError(f"module must be a module name, got {module!r}")
    if extra not in EXTRAS:
        raise ValueError(f"extra must be one of {sorted(EXTRAS)}, got {extra!r}")
    if not (isinstance(purpose, str) and purpose):
        raise TypeError(f"purpose must be a non-empty str, got {purpose!r}")


def missing_dependency(module: str, *, extra: str, purpose: str,
                       cause: ImportError | None = None) -> MissingDependencyError:
    """The error saying that ``purpose`` needs ``module``, which ``qdmod[extra]`` installs.

    Parameters
    ----------
    module : str
        The module that could not be imported (``"pybullet"``, ``"rerun.blueprint"``).
    extra : str
        The extra of :data:`EXTRAS` that installs it.
    purpose : str
        What needs it, as the subject of the message (``"the Rerun viewer"``).
    cause : ImportError, optional
        The import's own error; its text is added when the package is installed but
        fails to import (another module missing, a broken build).

    Returns
    -------
    MissingDependencyError
        With the message ``"{purpose} needs {package}: pip install 'qdmod[{extra}]'"``.
    """
    _check(module, extra, purpose)
    package = _distribution(module)
    message = f"{purpose} needs {package}: pip install 'qdmod[{extra}]'"
    top = module.partition(".")[0]
    missing = getattr(cause, "name", None)
    if cause is not None and not (isinstance(cause, ModuleNotFoundError) and missing
                                  and missing.partition(".")[0] == top):
        message += f" (importing {top} failed: {cause})"
    return MissingDependencyError(message, package=package, extra=extra, purpose=purpose,
                                  name=module)


@contextmanager
def optional_import(module: str, *, extra: str, purpose: str) -> Iterator[None]:
    """A block of imports of the optional package ``module``.

    An ``ImportError`` inside becomes a :class:`MissingDependencyError` naming the extra.
    While a module of :data:`BANNERS` is not imported yet, the block's standard output
    and error lose that module's banner line (and only it).

    For ``from package import name`` at the top of a module::

        with optional_import("matplotlib", extra="analysis", purpose="the figures"):
            from matplotlib.figure import Figure

    Parameters
    ----------
    module : str
        The optional package the block imports from.
    extra : str
        The extra of :data:`EXTRAS` that installs it.
    purpose : str
        What needs it (the subject of the message).

    Raises
    ------
    MissingDependencyError
        If an import in the block fails; the original error is its ``__cause__``.
    """
    _check(module, extra, purpose)
    top = module.partition(".")[0]
    quiet = _without_banner(BANNERS[top]) if top in BANNERS and top not in sys.modules \
        else nullcontext()
    try:
        with quiet:
            yield
    except MissingDependencyError:
        raise
    except ImportError as exc:
        raise missing_dependency(module, extra=extra, purpose=purpose, cause=exc) from exc


def require(module: str, *, extra: str, purpose: str) -> ModuleType:
    """Imports the optional module ``module``, or raises an error naming the extra.

    Parameters
    ----------
    module : str
        The module to import (``"pybullet"``, ``"rerun.blueprint"``).
    extra : str
        The extra of :data:`EXTRAS` that installs it (``"robots"``).
    purpose : str
        What needs it, the subject of the message (``"the modular-robot benchmark"``).

    Returns
    -------
    types.ModuleType
        The module, as ``importlib.import_module`` returns it.

    Raises
    ------
    MissingDependencyError
        If it cannot be imported: ``"{purpose} needs {package}: pip install
        'qdmod[{extra}]'"``, with the import's own error as ``__cause__``.
    """
    with optional_import(module, extra=extra, purpose=purpose):
        return importlib.import_module(module)
