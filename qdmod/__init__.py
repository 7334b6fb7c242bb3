"""qdmod: a pluggable quality-diversity research library with a modular-robot benchmark."""

from qdmod import evaluation, representations, robots, strategies, tasks
from qdmod.callbacks import Callback, ProgressBar
from qdmod.checkpoint import CheckpointError, UntrustedCheckpointError
from qdmod.checkpointer import Checkpointer
from qdmod.descriptor_space import DescriptorSpace
from qdmod.errors import ClusterLostError, MissingDependencyError, QdmodError
from qdmod.individuals import Individuals
from qdmod.lineage import LineageError, LineageRecorder
from qdmod.optimizer import Optimizer
from qdmod.representation import ObjectRepresentation, Representation
from qdmod.result import Result
from qdmod.robots.encoding import MorphologyError
from qdmod.robots.registration import register_env as _register_env
from qdmod.run_files import RunFolderError
from qdmod.run_lock import RunLockedError
from qdmod.run_state import RunState
from qdmod.safe_state import StateError, UntrustedStateError
from qdmod.task import Evaluations, GenomeView, Task

#: qdmod's version, the one place it is written (pyproject.toml reads it from here).
__version__ = "0.2.0.dev0"

_register_env()  # gymnasium.make("qdmod/ModularRobot-v1") works after `import qdmod`

def __getattr__(name: str) -> object:
    if name == "RerunLogger":  # imports rerun only when asked for
        from qdmod.viewer import RerunLogger

        return RerunLogger
    if name == "NoDisplayError":  # the viewer's, imported with it
        from qdmod.viewer.view import NoDisplayError

        return NoDisplayError
    raise AttributeError(f"module 'qdmod' has no attribute {name!r}")


__all__ = [
    "Callback",
    "CheckpointError",
    "Checkpointer",
    "ClusterLostError",
    "DescriptorSpace",
    "Evaluations",
    "GenomeView",
    "Individuals",
    "LineageError",
    "LineageRecorder",
    "MissingDependencyError",
    "MorphologyError",
    "NoDisplayError",
    "ObjectRepresentation",
    "Optimizer",
    "ProgressBar",
    "QdmodError",
    "Representation",
    "RerunLogger",
    "Result",
    "RunFolderError",
    "RunLockedError",
    "RunState",
    "StateError",
    "Task",
    "UntrustedCheckpointError",
    "UntrustedStateError",
    "__version__",
    "evaluation",
    "representations",
    "robots",
    "strategies",
    "tasks",
]
