"""The two EvoGym worlds used by the paper, as data (spec section 7)."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .voxel_object import EMPTY, FIXED, SOFT, VoxelObject, build_voxel_object

EPISODE_STEPS = 500
GOAL_BONUS = 1.0
UNSTABLE_PENALTY = -3.0


@dataclass(frozen=True)
class World:
    """A terrain object, where robots start, and the goal line on the COM's x."""

    name: str
    terrain: VoxelObject
    robot_origin: tuple[int, int]  # world cell of the body's bottom-left cell
    goal_x: float
    soft_terrain: bool  # True when terrain points move (per-instance state needed)


def _walker_grid() -> np.ndarray:
    return np.full((1, 100), FIXED, dtype=np.int64)


BRIDGE_PILLARS = (0, 5, 10, 18, 29, 46, 58, 59)


def _bridge_grid() -> np.ndarray:
    """60x5 soft rope bridge; returned top row first (world y=4 is row 0)."""
    rows_from_bottom = np.zeros((5, 60), dtype=np.int64)
    rows_from_bottom[0, :] = FIXED
    for y in (1, 2, 3, 4):
        rows_from_bottom[y, list(BRIDGE_PILLARS)] = FIXED
    for y in (3, 4):
        for x in range(60):
            if rows_from_bottom[y, x] == EMPTY:
                rows_from_bottom[y, x] = SOFT
    return rows_from_bottom[::-1].copy()


@lru_cache(maxsize=None)
def get_world(name: str) -> World:
    if name == "walker":
        return World("walker", build_voxel_object(_walker_grid(), (0, 0)), (1, 1), 99 * 0.1, False)
    if name == "bridge":
        return World("bridge", build_voxel_object(_bridge_grid(), (0, 0)), (2, 5), 60 * 0.1, True)
    raise ValueError(f"unknown env {name!r}: expected 'walker' or 'bridge'")


WORLD_NAMES = ("walker", "bridge")
