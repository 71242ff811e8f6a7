"""EvoGym's simulator API and custom-environment base under EvoGym's names.

`EvoSim`, `EvoViewer`, `EvoGymBase` and `EvoTaskVectorEnv` run the kernel, so they live in
this layer above `kernels` and `gym`; `EvoWorld` and `WorldObject` are worlds as data and
live in `envs.evo_world`. The package exposes them where EvoGym does: ``taichi_vox.EvoWorld``,
``taichi_vox.EvoSim``, ``taichi_vox.EvoViewer``, ``taichi_vox.WorldObject`` and
``taichi_vox.envs.EvoGymBase``. `envs` is a low layer that the kernels import, so
``taichi_vox.envs.EvoGymBase`` is resolved on first access (a module ``__getattr__`` in
`envs`): importing `envs` never imports this module, and there is no import circle.
"""
from ..envs.evo_world import EvoWorld, Pair, WorldObject
from .base import EvoGymBase
from .sim import EvoSim
from .vector import EvoTaskVectorEnv
from .viewer import EvoViewer

__all__ = ["EvoWorld", "WorldObject", "Pair", "EvoSim", "EvoViewer", "EvoGymBase", "EvoTaskVectorEnv"]
