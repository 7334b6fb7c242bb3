"""Live views and recordings of runs: :class:`RerunLogger` (the Rerun viewer).

``qdmod.viewer.RerunLogger`` is a :class:`~qdmod.Callback` that streams a run to the
Rerun viewer and/or saves it as an ``.rrd`` recording; :func:`find_recording` and
:func:`open_viewer` open a saved one (``qdmod view RUN_DIR``). See
``docs/viewing-runs.md``.
"""

from qdmod.errors import NoDisplayError
from qdmod.viewer.colours import FitnessRange
from qdmod.viewer.rerun_logger import APPLICATION_ID, SERIES, RerunLogger
from qdmod.viewer.view import (
    DEFAULT_BIND,
    RECORDING_NAME,
    display_problem,
    find_recording,
    open_viewer,
    spawn_viewer,
)

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_BIND",
    "RECORDING_NAME",
    "SERIES",
    "FitnessRange",
    "NoDisplayError",
    "RerunLogger",
    "display_problem",
    "find_recording",
    "open_viewer",
    "spawn_viewer",
]
