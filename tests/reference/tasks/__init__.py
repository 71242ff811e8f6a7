"""The NumPy definitions of EvoGym 2.0.0's 32 tasks: the reference that the kernel's
observations, rewards and terminations are checked against, and that is itself checked against
EvoGym's own recorded states (tests/envs/test_tasks_*.py)."""
from .base import Observation, ReferenceTask, Snapshot, StepView
from .locomotion import LOCOMOTION_TASKS
from .manipulation import MANIPULATION_TASKS
from .shape import SHAPE_TASKS

REFERENCE_TASKS = {**LOCOMOTION_TASKS, **MANIPULATION_TASKS, **SHAPE_TASKS}


def reference_task(task_id: str) -> ReferenceTask:
    return REFERENCE_TASKS[task_id]


__all__ = ["LOCOMOTION_TASKS", "MANIPULATION_TASKS", "Observation", "REFERENCE_TASKS", "ReferenceTask", "SHAPE_TASKS",
           "Snapshot", "StepView", "reference_task"]
