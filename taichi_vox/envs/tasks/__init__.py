"""EvoGym's tasks as data and small batched functions (see `base`)."""
from .base import Observation, Snapshot, StepView, Task

__all__ = ["Observation", "Snapshot", "StepView", "Task"]
