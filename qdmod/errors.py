"""qdmod's errors: one base, :class:`QdmodError`, for every error qdmod defines.

Each error also subclasses the built-in exception it has always been, so code that
catches the built-in type keeps working, and ``except qdmod.QdmodError`` catches every
error qdmod itself reports about its inputs, files and installation:

- :class:`qdmod.checkpoint.CheckpointError`, also a ``RuntimeError``: a checkpoint that
  is missing, corrupt or not a qdmod checkpoint; its subclass
  :class:`qdmod.checkpoint.UntrustedCheckpointError`: a checkpoint holding a pickle, read
  without ``trust_checkpoint=True``;
- :class:`qdmod.safe_state.StateError`, also a ``ValueError``: a run state that cannot
  be stored as data, or a stored one that does not rebuild; its subclass
  :class:`qdmod.safe_state.UntrustedStateError`: one holding a pickle, read without
  ``trust``;
- :class:`qdmod.lineage.LineageError`, also a ``RuntimeError``: a lineage file that
  cannot be opened or holds no qdmod lineage;
- :class:`qdmod.run_lock.RunLockedError`, also a ``RuntimeError``: a run folder that
  another run or resume is writing to (the message names it);
- :class:`qdmod.robots.encoding.MorphologyError`, also a ``ValueError``: a malformed
  robot genome or morphology document;
- :class:`qdmod.run_files.RunFolderError`, also a ``ValueError``: a file of a run
  folder that cannot be read as what it should be (the message names the file);
- :class:`MissingDependencyError`, also an ``ImportError``: an optional dependency that
  is not installed (:mod:`qdmod.optional`);
- :class:`ClusterLostError`, also a ``RuntimeError``: the Dask scheduler (or the
  connection to it) was lost during a run, which then stops instead of waiting forever;
- :class:`qdmod.viewer.view.NoDisplayError`, also a ``RuntimeError``: the native Rerun
  viewer asked for where there is no display (``qdmod view --web`` needs none).

The errors live beside the code that raises them; this module re-exports them (importing
them only when asked for, so ``import qdmod.errors`` stays cheap), and ``qdmod`` exports
them all.

Arguments of the wrong type or value are the built-in ``TypeError`` and ``ValueError``
(see :mod:`qdmod.checks`), not qdmod errors.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported on first use at run time (see __getattr__)
    from qdmod.checkpoint import CheckpointError, UntrustedCheckpointError
    from qdmod.lineage.store import LineageError
    from qdmod.robots.encoding import MorphologyError
    from qdmod.run_files import RunFolderError
    from qdmod.run_lock import RunLockedError
    from qdmod.safe_state import StateError, UntrustedStateError
    from qdmod.viewer.view import NoDisplayError

__all__ = ["CheckpointError", "ClusterLostError", "LineageError", "MissingDependencyError",
           "MorphologyError", "NoDisplayError", "QdmodError", "RunFolderError",
           "RunLockedError", "StateError", "UntrustedCheckpointError", "UntrustedStateError"]


def one_line(exc: BaseException) -> str:
    """``exc``'s message on one line (its type's name if it has none), for error messages."""
    return " ".join(str(exc).split()) or type(exc).__name__


class QdmodError(Exception):
    """The base of every error qdmod defines.

    Catch it to handle any of them::

        try:
            opt = qdmod.Optimizer.resume(run_dir)
        except qdmod.QdmodError as exc:
            print(f"cannot resume: {exc}")
    """


class MissingDependencyError(QdmodError, ImportError):
    """An optional dependency of qdmod is not installed (or fails to import).

    The message names what needs it, the package and the extra that installs it, for
    example ``"the modular-robot benchmark needs pybullet: pip install 'qdmod[robots]'"``.
    Raised by :func:`qdmod.optional.require`.

    Parameters
    ----------
    message : str
        The whole message.
    package : str, optional
        The distribution to install (``"pybullet"``, ``"rerun-sdk"``, ...).
    extra : str, optional
        qdmod's extra that installs it (``"robots"``, ``"rerun"``, ...).
    purpose : str, optional
        What needs it (``"the modular-robot benchmark"``).
    name : str, optional
        The module whose import failed (``ImportError.name``).

    Attributes
    ----------
    package, extra, purpose : str or None
        As given.
    """

    def __init__(self, message: str, *, package: str | None = None, extra: str | None = None,
                 purpose: str | None = None, name: str | None = None) -> None:
        super().__init__(message, name=name)
        self.package = package
        self.extra = extra
        self.purpose = purpose


class ClusterLostError(QdmodError, RuntimeError):
    """The Dask scheduler, or the connection to it, was lost during a run.

    Raised by :class:`~qdmod.evaluation.Evaluator` (and so by ``Optimizer.run`` and
    ``qdmod run --scheduler``) when the client has not been connected to its scheduler
    for the evaluator's ``cluster_timeout`` (60 s by default, or the
    ``QDMOD_CLUSTER_TIMEOUT`` environment variable), or has closed itself. The batch in
    flight is lost; everything checkpointed before it is not: the run continues from its
    last checkpoint with ``qdmod resume RUN_DIR`` (on a new cluster with ``--scheduler``,
    or locally).
    """


#: The errors defined elsewhere, by the module that defines them (imported on first use:
#: those modules import this one for QdmodError).
_ELSEWHERE = {
    "CheckpointError": "qdmod.checkpoint",
    "LineageError": "qdmod.lineage.store",
    "MorphologyError": "qdmod.robots.encoding",
    "NoDisplayError": "qdmod.viewer.view",
    "RunFolderError": "qdmod.run_files",
    "RunLockedError": "qdmod.run_lock",
    "StateError": "qdmod.safe_state",
    "UntrustedCheckpointError": "qdmod.checkpoint",
    "UntrustedStateError": "qdmod.safe_state",
}


def __getattr__(name: str) -> Any:
    if name in _ELSEWHERE:
        return getattr(importlib.import_module(_ELSEWHERE[name]), name)
    raise AttributeError(f"module 'qdmod.errors' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_ELSEWHERE})
