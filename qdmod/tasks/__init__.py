"""Tasks by name: the registry and the reference tasks.

The registry is :func:`make`, :func:`register_task` and :func:`from_config`; the
reference tasks are cheap vectorised benchmarks for testing and comparing strategies.

Built in: ``sphere`` (:class:`Sphere`), ``arm`` (:class:`Arm`), ``locomotion``
(:class:`qdmod.robots.Locomotion`) and ``surrogate-locomotion``, alias ``surrogate``
(:class:`qdmod.robots.SurrogateLocomotion`). The robot tasks are registered by
``"module:Class"`` strings, so the simulator is imported only when one is made.
"""

from qdmod.tasks.arm import Arm
from qdmod.tasks.registry import (
    ENTRY_POINT_GROUP,
    TaskSpec,
    available_tasks,
    from_config,
    make,
    register_task,
    task_capabilities,
    task_spec,
)
from qdmod.tasks.sphere import Sphere

register_task("sphere", Sphere)
register_task("arm", Arm)
register_task("locomotion", "qdmod.robots.locomotion:Locomotion")
register_task("surrogate-locomotion", "qdmod.robots.surrogate:SurrogateLocomotion",
              aliases=("surrogate",))

__all__ = [
    "ENTRY_POINT_GROUP",
    "Arm",
    "Sphere",
    "TaskSpec",
    "available_tasks",
    "from_config",
    "make",
    "register_task",
    "task_capabilities",
    "task_spec",
]
