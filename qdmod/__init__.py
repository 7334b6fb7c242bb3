"""qdmod: a pluggable quality-diversity research library with a modular-robot benchmark."""

from qdmod import strategies, tasks
from qdmod.descriptor_space import DescriptorSpace
from qdmod.individuals import Individuals
from qdmod.representation import ObjectRepresentation, Representation
from qdmod.task import Evaluations, Task

__version__ = "0.1.0.dev0"

__all__ = [
    "DescriptorSpace",
    "Evaluations",
    "Individuals",
    "ObjectRepresentation",
    "Representation",
    "Task",
    "__version__",
    "strategies",
    "tasks",
]
