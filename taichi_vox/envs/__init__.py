"""Worlds, tasks and body topology as data."""
from .body_utils import (
    VOXEL_TYPES,
    draw,
    get_full_connectivity,
    get_uniform,
    has_actuator,
    is_connected,
    sample_robot,
)
from .voxel_object import VoxelObject, build_voxel_object
from .worlds import EPISODE_STEPS, WORLD_NAMES, World, get_world

__all__ = [
    "VoxelObject", "build_voxel_object", "World", "get_world", "EPISODE_STEPS", "WORLD_NAMES",
    # EvoGym's body utilities (evogym.utils names), see body_utils
    "VOXEL_TYPES", "get_uniform", "draw", "sample_robot", "is_connected", "has_actuator", "get_full_connectivity",
]
