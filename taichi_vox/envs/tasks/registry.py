"""The one registry of tasks: gymnasium ids, the CLI's choices and analysis labels read it."""
from __future__ import annotations

import importlib
import importlib.util

from ..task_worlds import TASK_IDS
from .base import Task


GROUPS = (("locomotion", "LOCOMOTION_TASKS"), ("manipulation", "MANIPULATION_TASKS"), ("shape", "SHAPE_TASKS"))


def _collect() -> dict[str, Task]:
    tasks: dict[str, Task] = {}
    for module, name in GROUPS:
        if importlib.util.find_spec(f"{__package__}.{module}") is None:
            continue  # a group not written yet: its tasks are not offered
        tasks.update(getattr(importlib.import_module(f"{__package__}.{module}"), name))
    unknown = sorted(set(tasks) - set(TASK_IDS))
    if unknown:
        raise RuntimeError(f"task definitions for ids EvoGym does not have: {unknown}")
    return {t: tasks[t] for t in TASK_IDS if t in tasks}  # EvoGym's order


TASKS: dict[str, Task] = _collect()


def get_task(task_id: str) -> Task:
    if task_id not in TASKS:
        raise ValueError(f"unknown task {task_id!r}: expected one of {', '.join(TASKS)}")
    return TASKS[task_id]
