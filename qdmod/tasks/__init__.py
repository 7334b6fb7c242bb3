"""Reference tasks: cheap, vectorised benchmarks for testing and comparing strategies."""

from qdmod.tasks.arm import Arm
from qdmod.tasks.sphere import Sphere

__all__ = ["Arm", "Sphere"]
