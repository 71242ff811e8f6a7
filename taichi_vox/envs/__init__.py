"""Worlds, tasks and body topology as data.

`EvoWorld` / `WorldObject` (EvoGym's world-building API) are data and live here
(`evo_world`). `EvoGymBase` is EvoGym's name ``evogym.envs.EvoGymBase``, but it runs the
kernel, which imports this package: it lives in `taichi_vox.evogym_api.base` and is resolved
here only on first access (module ``__getattr__``), so importing `envs` stays free of the
kernel and no import circle forms.
"""
from .body_utils import (
    VOXEL_TYPES,
    draw,
    get_full_connectivity,
    get_uniform,
    has_actuator,
    is_connected,
    sample_robot,
)
from .evo_world import EvoWorld, WorldObject
from .voxel_object import VoxelObject, build_voxel_object
from .worlds import EPISODE_STEPS, WORLD_NAMES, World, get_world

__all__ = [
    "VoxelObject", "build_voxel_object", "EvoWorld", "WorldObject", "World", "get_world", "EPISODE_STEPS", "WORLD_NAMES",
    # EvoGym's body utilities (evogym.utils names), see body_utils
    "VOXEL_TYPES", "get_uniform", "draw", "sample_robot", "is_connected", "has_actuator", "get_full_connectivity",
]


def __getattr__(name):
    if name == "EvoGymBase":
        from ..evogym_api.base import EvoGymBase

        return EvoGymBase
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
