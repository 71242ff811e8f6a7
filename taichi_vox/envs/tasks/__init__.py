"""EvoGym's tasks as data (see `base`), one module per family; `registry` lists them."""
from .base import ObsPart, RewardRule, Task

__all__ = ["ObsPart", "RewardRule", "Task"]
