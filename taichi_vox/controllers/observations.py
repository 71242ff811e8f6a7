"""NumPy reference observations of the research code's controllers (physics spec section 8).

Each cell of a body contributes 8 numbers: the one-hot of its material code (index = code
0..4), its volume ``area / 0.01 - 1`` (shoelace area of the quad TR, TL, BL, BR), and its
velocity (mean of its 4 corner velocities). Empty cells and cells outside the grid give
[1,0,0,0,0], 0, 0, 0. These builders are slow but plain, so tests and the EvoGym parity
bench can drive both simulators with the same inputs.

Padding rule for a global controller whose ``grid_shape`` is larger than the body: the body
sits at the bottom-left of the grid (its rows at the bottom, its columns at the left), the
same placement that body mutation normalises to.
"""
from __future__ import annotations

import numpy as np

from ..envs.voxel_object import VoxelObject
from .constants import N_FEATURES

N_MATERIALS = 5
ACTUATORS = (3, 4)
# corner slots in a corner table are TL, TR, BR, BL; the volume takes them as TR, TL, BL, BR
_VOLUME_ORDER = (1, 0, 3, 2)
_REST_AREA = 0.01
_PAD = np.array([1, 0, 0, 0, 0, 0, 0, 0], dtype=np.float64)


def _check_body(body) -> np.ndarray:
    body = np.asarray(body)
    if body.ndim != 2 or body.size == 0:
        raise ValueError(f"body must be a non-empty 2D matrix, got shape {body.shape}")
    if body.min() < 0 or body.max() >= N_MATERIALS:
        raise ValueError("body materials must be codes 0..4")
    return body.astype(np.int64)


def _placement(body_shape: tuple[int, int], grid_shape) -> tuple[int, int, int]:
    """(grid H, grid W, row offset) of a body placed bottom-left in grid_shape."""
    h, w = body_shape
    gh, gw = (h, w) if grid_shape is None else (int(grid_shape[0]), int(grid_shape[1]))
    if gh < h or gw < w:
        raise ValueError(f"grid_shape {(gh, gw)} is smaller than the body {(h, w)}")
    return gh, gw, gh - h


def corner_table(voxel_object: VoxelObject, shape: tuple[int, int] | None = None) -> np.ndarray:
    """(H, W, 4) point indices TL, TR, BR, BL per grid cell, -1 where there is no cell.

    ``shape`` defaults to the body's own grid; a larger shape places the body bottom-left.
    """
    gh, gw, dr = _placement(voxel_object.grid.shape, shape)
    table = -np.ones((gh, gw, 4), dtype=np.int64)
    rows, cols = voxel_object.cell_rc[:, 0] + dr, voxel_object.cell_rc[:, 1]
    table[rows, cols] = voxel_object.cell_corners
    return table


def quad_volume(corners_xy: np.ndarray) -> np.ndarray:
    """Volume feature of quads given as (..., 4, 2) corner positions in TL, TR, BR, BL order."""
    p = corners_xy[..., _VOLUME_ORDER, :]
    x, y = p[..., 0], p[..., 1]
    area = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1))
    return area / _REST_AREA - 1.0


def cell_features(body, cell_corners: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """(H, W, 8) features of every cell of ``body`` (table and body of the same shape)."""
    body = _check_body(body)
    cell_corners = np.asarray(cell_corners, dtype=np.int64)
    if cell_corners.shape != body.shape + (4,):
        raise ValueError(f"cell_corners must have shape {body.shape + (4,)}, got {cell_corners.shape}")
    pos, vel = np.asarray(pos, dtype=np.float64), np.asarray(vel, dtype=np.float64)
    feats = np.zeros(body.shape + (N_FEATURES,), dtype=np.float64)
    feats[..., :N_MATERIALS] = np.eye(N_MATERIALS)[body]
    filled = body != 0
    if np.any(cell_corners[filled] < 0):
        raise ValueError("a non-empty cell has no corners in cell_corners")
    idx = cell_corners[filled]  # (n, 4)
    feats[filled, 5] = quad_volume(pos[idx])
    feats[filled, 6:8] = vel[idx].mean(axis=1)
    return feats


def _pad_bottom_left(arr: np.ndarray, shape: tuple[int, int], fill) -> np.ndarray:
    gh, gw, dr = _placement(arr.shape[:2], shape)
    out = np.empty((gh, gw) + arr.shape[2:], dtype=arr.dtype)
    out[...] = fill
    out[dr:, : arr.shape[1]] = arr
    return out


def actuator_neighbourhoods(body) -> np.ndarray:
    """(n_actuators, 9) flat cell indices r*W+c of each actuator's 3x3 block, -1 outside.

    Actuators in scan order; block order row offset -1..1 (outer), col offset -1..1 (inner).
    """
    body = _check_body(body)
    h, w = body.shape
    rows, cols = np.nonzero(np.isin(body, ACTUATORS))
    d = np.array([-1, 0, 1])
    r = rows[:, None, None] + d[None, :, None]
    c = cols[:, None, None] + d[None, None, :]
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    return np.where(inside, r * w + c, -1).reshape(len(rows), 9)


def modular_observations(body, cell_corners, pos, vel, time_signal: float) -> np.ndarray:
    """(n_actuators, 73) local observations: the 3x3 blocks' features, then the time signal."""
    feats = cell_features(body, cell_corners, pos, vel).reshape(-1, N_FEATURES)
    feats = np.vstack([feats, _PAD])  # index -1 -> padding row
    blocks = feats[actuator_neighbourhoods(body)]  # (n_act, 9, 8)
    obs = np.empty((len(blocks), 9 * N_FEATURES + 1), dtype=np.float64)
    obs[:, :-1] = blocks.reshape(len(blocks), -1)
    obs[:, -1] = time_signal
    return obs


def global_observations(
    body, cell_corners, pos, vel, time_signal: float, grid_shape: tuple[int, int] | None = None
) -> np.ndarray:
    """(8*H*W + 1,) features of every grid cell in row-major order, then the time signal.

    ``grid_shape`` (default: the body's shape) may exceed the body; the body then sits at the
    bottom-left and the extra cells are padding. ``cell_corners`` may have the body's shape or
    be already padded to ``grid_shape`` (as returned by ``corner_table(obj, grid_shape)``).
    """
    body = _check_body(body)
    cell_corners = np.asarray(cell_corners, dtype=np.int64)
    shape = body.shape if grid_shape is None else tuple(int(v) for v in grid_shape)
    padded_body = _pad_bottom_left(body, shape, 0)
    if cell_corners.shape[:2] != shape:
        cell_corners = _pad_bottom_left(cell_corners, shape, -1)
    feats = cell_features(padded_body, cell_corners, pos, vel)
    return np.append(feats.reshape(-1), float(time_signal))


def global_action_indices(body, grid_shape: tuple[int, int] | None = None) -> np.ndarray:
    """Indices into the global network's H*W outputs of the body's actuators, in scan order."""
    body = _check_body(body)
    shape = body.shape if grid_shape is None else tuple(int(v) for v in grid_shape)
    padded = _pad_bottom_left(body, shape, 0)
    return np.flatnonzero(np.isin(padded.reshape(-1), ACTUATORS))
