"""The paper's two worlds written out by hand from the spec (section 7), to check the
packaged world files against."""
import numpy as np

from taichi_vox.envs.voxel_object import EMPTY, FIXED, SOFT

BRIDGE_PILLARS = (0, 5, 10, 18, 29, 46, 58, 59)


def walker_grid() -> np.ndarray:
    return np.full((1, 100), FIXED, dtype=np.int64)


def bridge_grid() -> np.ndarray:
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
