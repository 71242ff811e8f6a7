"""Worlds, tasks and body topology as data."""
from .voxel_object import VoxelObject, build_voxel_object
from .worlds import EPISODE_STEPS, WORLD_NAMES, World, get_world

__all__ = ["VoxelObject", "build_voxel_object", "World", "get_world", "EPISODE_STEPS", "WORLD_NAMES"]
