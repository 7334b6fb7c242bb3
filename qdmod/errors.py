"""qdmod's errors, every one of them: one base, :class:`QdmodError`, and its kinds.

This module is the package's ground floor: it imports nothing from qdmod, so every
module can import its errors from here and none has to import another for an error
class (the model is gymnasium's ``gymnasium/error.py``). The modules that raise an error
re-export it where it has always been importable (``qdmod.run.checkpoint_format.CheckpointError``
is this module's class), and ``qdmod`` exports them all.

Each error also subclasses the built-in exception it has always been (or the one a
caller would catch), so code that catches the built-in type keeps working, and ``except
qdmod.QdmodError`` catches every error qdmod itself reports about its inputs, files,
installation and call order:

- :class:`CheckpointError` (``RuntimeError``): a checkpoint that is missing, corrupt or
  not a qdmod checkpoint; :class:`UntrustedCheckpointError`: one holding a pickle, read
  without ``trust_checkpoint=True``;
- :class:`StateError` (``ValueError``): a run state that cannot be stored as data, or a
  stored one that does not rebuild; :class:`UntrustedStateError`: one holding a pickle,
  read without ``trust``;
- :class:`LineageError` (``RuntimeError``): a lineage file that cannot be opened or
  holds no qdmod lineage; :class:`LineageExistsError` (also ``FileExistsError``): a new
  run's lineage file exists already; :class:`UnknownIndividualError` (also
  ``KeyError``): an id the lineage does not hold;
- :class:`RunFolderError` (``ValueError``): a file of a run folder that cannot be read
  as what it should be; :class:`MissingRunFolderError` (also ``FileNotFoundError``): no
  run folder (or no such file) where one is named;
- :class:`RunLockedError` (``RuntimeError``): a run folder another run or resume is
  writing to;
- :class:`MorphologyError` (``ValueError``): a malformed robot genome or morphology
  document;
- :class:`UnknownTaskError` (``KeyError``): a run's task that is not registered, so the
  run cannot be rebuilt;
- :class:`CallOrderError` (``RuntimeError``): a method called out of order: ``ask()``
  twice, ``tell()`` without ``ask()``, a strategy used before ``setup()``, a state taken
  with a batch in flight, a closed simulator used;
- :class:`StrategyError` (``RuntimeError``): a strategy's library broke one of qdmod's
  invariants (pymoo's population is not the strategy's);
- :class:`SimulatorError` (``RuntimeError``): the physics engine refused to build what
  it was asked to;
- :class:`WorkerStartError` (``RuntimeError``): local worker processes die as they
  start;
- :class:`MissingDependencyError` (``ImportError``): an optional dependency that is
  not installed (:mod:`qdmod.optional`);
- :class:`ClusterLostError` (``RuntimeError``): the Dask scheduler (or the connection
  to it) was lost during a run; :class:`ClusterUnreachableError` (``ConnectionError``):
  it cannot be reached when the run starts;
- :class:`ViewerError` (``RuntimeError``): the Rerun viewer did not start;
  :class:`NoDisplayError`: the native viewer asked for where there is no display
  (``qdmod view --web`` needs none).

Arguments of the wrong type or value are the built-in ``TypeError`` and ``ValueError``
(see :mod:`qdmod.checks`), not qdmod errors.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["CallOrderError", "CheckpointError", "ClusterLostError",
           "ClusterUnreachableError", "LineageError", "LineageExistsError",
           "MissingDependencyError", "MissingRunFolderError", "MorphologyError",
           "NoDisplayError", "QdmodError", "RunFolderError", "RunLockedError",
           "SimulatorError", "StateError", "StrategyError", "UnknownIndividualError",
           "UnknownTaskError", "UntrustedCheckpointError", "UntrustedStateError",
           "ViewerError", "WorkerStartError"]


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


class _MessageKeyError(KeyError):
    """A ``KeyError`` whose text is its message (``KeyError`` quotes it, as a key)."""

    def __str__(self) -> str:
        return str(self.args[0]) if len(self.args) == 1 else super().__str__()


# --------------------------------------------------------------------------- run folders


class CheckpointError(QdmodError, RuntimeError):
    """A checkpoint that is missing, unreadable or not a qdmod checkpoint.

    A :class:`QdmodError` and, as before, a ``RuntimeError``.
    """


class UntrustedCheckpointError(CheckpointError):
    """A checkpoint that holds a pickle, read without ``trust=True``.

    Reading it could run code; the message says how to load it if you wrote it.
    """


class StateError(QdmodError, ValueError):
    """A run state that cannot be stored as data, or a stored one that does not decode.

    The message says where in the state the problem is (``strategy.archive.solution``).
    """


class UntrustedStateError(StateError):
    """A run state that holds a pickle (a part that opted in), read without ``trust``."""


class RunFolderError(QdmodError, ValueError):
    """A file of a run folder that cannot be read as what it should be.

    The message names the file and the problem, in one line.
    """


class MissingRunFolderError(FileNotFoundError, RunFolderError):
    """No run folder, or no such file, where one is named (also a ``FileNotFoundError``)."""


class RunLockedError(QdmodError, RuntimeError):
    """A run folder is in use by another writer (another run or resume).

    Parameters
    ----------
    message : str
        The whole message, naming the folder and the holder.
    path : Path, optional
        The lock file.
    holder : dict, optional
        What the lock file says about the holder (``pid``, ``host``, ``started``,
        ``command``); empty if it says nothing readable.

    Attributes
    ----------
    path : Path or None
        As given.
    holder : dict
        As given (empty if not given).
    """

    def __init__(self, message: str, *, path: Path | None = None,
                 holder: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.path = path
        self.holder = dict(holder or {})


class LineageError(QdmodError, RuntimeError):
    """A lineage file that cannot be opened or does not hold a qdmod lineage.

    A :class:`QdmodError` and, as before, a ``RuntimeError``.
    """


class LineageExistsError(FileExistsError, LineageError):
    """A new run's lineage file exists already (also a ``FileExistsError``)."""


class UnknownIndividualError(QdmodError, _MessageKeyError):
    """An individual id the lineage does not hold (also a ``KeyError``, as before)."""


# --------------------------------------------------------------------------- inputs


class MorphologyError(QdmodError, ValueError):
    """A morphology, or its JSON document, is malformed or breaks a limit.

    A :class:`QdmodError` and, as before, a ``ValueError``.

    The message names the problem and, where it applies, the path of faces from the
    root to the module concerned (for example ``"root.front.left: ..."``).
    """


class UnknownTaskError(QdmodError, _MessageKeyError):
    """A run's task that is not registered, so the run cannot be rebuilt (a ``KeyError``)."""


# --------------------------------------------------------------------------- running


class CallOrderError(QdmodError, RuntimeError):
    """A method called out of order (a ``RuntimeError``, as before).

    ``ask()`` twice without a ``tell()``, ``tell()`` without an ``ask()``, a strategy used
    before ``setup()``, a state taken or a checkpoint written with a batch asked but not
    told, a closed simulator used. The message says what to call first.
    """


class StrategyError(QdmodError, RuntimeError):
    """A strategy's library broke an invariant qdmod relies on (a bug, reported)."""


class SimulatorError(QdmodError, RuntimeError):
    """The physics engine could not build or connect what it was asked to."""


class WorkerStartError(QdmodError, RuntimeError):
    """Local worker processes die as they start, before evaluating anything."""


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


class ClusterUnreachableError(QdmodError, ConnectionError):
    """The Dask scheduler cannot be reached when a run starts (a ``ConnectionError``)."""


# --------------------------------------------------------------------------- viewer


class ViewerError(QdmodError, RuntimeError):
    """The Rerun viewer did not start (exited, or did not listen in time)."""


class NoDisplayError(ViewerError):
    """The native Rerun viewer cannot open a window: there is no display."""
