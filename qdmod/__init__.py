"""qdmod: a pluggable quality-diversity research library with a modular-robot benchmark."""

from qdmod import representations, strategies, tasks
from qdmod.callbacks import Callback, ProgressBar
from qdmod.descriptor_space import DescriptorSpace
from qdmod.individuals import Individuals
from qdmod.optimizer import Optimizer
from qdmod.representation import ObjectRepresentation, Representation
from qdmod.result import Result
from qdmod.task import Evaluations, Task

__version__ = "0.1.0.dev0"

__all__ = [
    "Callback",
    "DescriptorSpace",
    "Evaluations",
    "Individuals",
    "ObjectRepresentation",
    "Optimizer",
    "ProgressBar",
    "Representation",
    "Result",
    "Task",
    "__version__",
    "representations",
    "strategies",
    "tasks",
]
