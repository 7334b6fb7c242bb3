"""qdmod: a pluggable quality-diversity research library with a modular-robot benchmark."""

from qdmod import evaluation, representations, robots, strategies, tasks
from qdmod.callbacks import Callback, ProgressBar
from qdmod.descriptor_space import DescriptorSpace
from qdmod.errors import (
    CallOrderError,
    CheckpointError,
    ClusterLostError,
    ClusterUnreachableError,
    LineageError,
    LineageExistsError,
    MissingDependencyError,
    MissingRunFolderError,
    MorphologyError,
    NoDisplayError,
    QdmodError,
    RunFolderError,
    RunLockedError,
    SimulatorError,
    StateError,
    StrategyError,
    UnknownIndividualError,
    UnknownTaskError,
    UntrustedCheckpointError,
    UntrustedStateError,
    ViewerError,
    WorkerStartError,
)
from qdmod.individuals import Individuals
from qdmod.lineage import LineageRecorder
from qdmod.optimizer import Optimizer
from qdmod.representation import ObjectRepresentation, Representation
from qdmod.robots.registration import register_env as _register_env
from qdmod.run.checkpoint_callback import Checkpointer
from qdmod.run.result import Result
from qdmod.run.state import RunState
from qdmod.task import Evaluations, GenomeView, Task
from qdmod.versions import __version__

_register_env()  # gymnasium.make("qdmod/ModularRobot-v1") works after `import qdmod`

def __getattr__(name: str) -> object:
    if name == "RerunLogger":  # imports rerun only when asked for
        from qdmod.viewer import RerunLogger

        return RerunLogger
    raise AttributeError(f"module 'qdmod' has no attribute {name!r}")


__all__ = [
    "CallOrderError",
    "Callback",
    "CheckpointError",
    "Checkpointer",
    "ClusterLostError",
    "ClusterUnreachableError",
    "DescriptorSpace",
    "Evaluations",
    "GenomeView",
    "Individuals",
    "LineageError",
    "LineageExistsError",
    "LineageRecorder",
    "MissingDependencyError",
    "MissingRunFolderError",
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
    "SimulatorError",
    "StateError",
    "StrategyError",
    "Task",
    "UnknownIndividualError",
    "UnknownTaskError",
    "UntrustedCheckpointError",
    "UntrustedStateError",
    "ViewerError",
    "WorkerStartError",
    "__version__",
    "evaluation",
    "representations",
    "robots",
    "strategies",
    "tasks",
]
