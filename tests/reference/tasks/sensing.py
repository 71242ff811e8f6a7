"""The NumPy reference's observation helpers (EvoGym's), batched over N environments: pure
NumPy functions of `Snapshot` arrays. The kernel's twins are in `taichi_vox.kernels.observations`
and `taichi_vox.kernels.readback`.

Every input is in simulation units (0.1 per voxel), shaped (N, n_points, 2); padded points
(past an environment's real point count) are NaN and are ignored. Every output is in the
units EvoGym's task classes return (``BenchmarkBase`` in ``evogym/envs/base.py``: simulation
units, the floor/ceiling distances included).

Each function names the EvoGym 2.0.0 function it mirrors. These are written from the
definitions (not from EvoGym's code) and agree with EvoGym to rounding (about 1e-15); the
only place where rounding can matter more is the orientation estimate, whose clamps and
reflection test are discontinuous (see `orientation`).
"""
from __future__ import annotations

import numpy as np

from taichi_vox.envs.constants import EVOGYM_PI, VOXEL_SIZE


def point_mask(points: np.ndarray) -> np.ndarray:
    """(N, P) bool: the points that exist (not NaN padding)."""
    return ~np.isnan(points[..., 0])


def com(points: np.ndarray) -> np.ndarray:
    """(N, 2) mean of each environment's valid points.

    Mirrors EvoGym's ``np.mean(object_pos_at_time(...), axis=1)`` (the COM every task's reward
    uses) and, applied to velocities, ``EvoGymBase.get_vel_com_obs`` / ``get_pos_com_obs``."""
    valid = point_mask(points)
    total = np.where(valid[..., None], points, 0.0).sum(axis=1)
    return total / valid.sum(axis=1)[:, None]


def com_velocity(vel: np.ndarray) -> np.ndarray:
    """(N, 2) the COM velocity: ``BenchmarkBase.get_vel_com_obs(name)`` (mean of the points'
    velocities, simulation units)."""
    return com(vel)


def relative_positions(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``BenchmarkBase.get_relative_pos_obs(name)``: every point minus the COM, flattened in
    EvoGym's order (all x offsets, then all y offsets: EvoGym flattens a (2, n) array).

    Returns (values (N, 2P), valid (N, 2P)); for a padded environment with n < P points the
    first n entries are its x offsets and entries P..P+n-1 its y offsets; `assemble_observation`
    packs them into EvoGym's dense [x_0..x_{n-1}, y_0..y_{n-1}] layout."""
    valid = point_mask(points)
    rel = points - com(points)[:, None, :]
    rel = np.where(valid[..., None], rel, 0.0)
    values = np.concatenate([rel[..., 0], rel[..., 1]], axis=1)
    return values, np.concatenate([valid, valid], axis=1)


def assemble_observation(*parts) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate observation parts in EvoGym's order and pack each environment's valid
    entries to the front: (values (N, D), valid (N, D)), environment i's first D_i entries
    being exactly EvoGym's observation vector, the rest 0 and not valid.

    A part is an (N, k) array (all valid) or a (values, valid) pair such as
    `relative_positions` returns."""
    vals, oks = [], []
    for part in parts:
        v, ok = part if isinstance(part, tuple) else (part, None)
        v = np.asarray(v, dtype=np.float64)
        if v.ndim == 1:
            v = v[:, None]
        vals.append(v)
        oks.append(np.ones(v.shape, dtype=bool) if ok is None else np.asarray(ok, dtype=bool))
    values, valid = np.concatenate(vals, axis=1), np.concatenate(oks, axis=1)
    if not valid.all():
        order = np.argsort(~valid, axis=1, kind="stable")  # valid entries first, in order
        values = np.take_along_axis(values, order, axis=1)
        valid = np.take_along_axis(valid, order, axis=1)
    return np.where(valid, values, 0.0), valid


def eigen_mean(points: np.ndarray) -> np.ndarray:
    """(N, 2) the mean of each environment's valid points summed in the order Eigen 3.4's
    vectorized ``rowwise().sum()`` uses on a 2 x n matrix (EvoGym's C++ COM, e.g. in
    ``Environment::object_orientation_at_time``): p = x_0, then p += ((x_i + x_i+1) +
    (x_i+2 + x_i+3)) for i = 1, 5, ... while i < ((n - 1) & ~3), then the rest one by one.

    The orientation's clamps turn last-bit differences of the COM into visible jumps, so this
    order matters there (and only there)."""
    valid = point_mask(points)
    x = np.where(valid[..., None], points, 0.0)
    n = valid.sum(axis=1)
    n_blocks = ((n - 1) & ~3) // 4  # full blocks of four after x_0
    acc = x[:, 0].copy()
    P = x.shape[1]
    for j in range(max(0, (P - 1) // 4)):
        i = 1 + 4 * j
        block = (x[:, i] + x[:, i + 1]) + (x[:, i + 2] + x[:, i + 3])
        acc = np.where((j < n_blocks)[:, None], acc + block, acc)
    tail = 1 + 4 * n_blocks  # first index after the blocks
    for t in range(3):
        idx = tail + t
        take = idx < n
        val = np.take_along_axis(x, np.minimum(idx, P - 1)[:, None, None].repeat(2, axis=2), axis=1)[:, 0]
        acc = np.where(take[:, None], acc + val, acc)
    return acc / n[:, None]


def orientation(points: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """(N,) EvoGym's orientation estimate, ``Environment::object_orientation_at_time`` (C++,
    ``simulator_cpp/SimulatorCPP/Environment.cpp``), which every task's ``get_ort_obs`` and
    ``object_orientation_at_time`` return.

    With r_j = p_j - com(p) now and r0_j the same at reset (snapshot 0):
    cos_j = (r_j/|r_j|) . (r0_j/|r0_j|), replaced by 0.99999 where |r_j||r0_j| < 1e-7 and
    clamped to +-0.99999 outside [-1, 1]; angle = sum_j acos(cos_j) |r0_j| / sum_j |r0_j|;
    where sum_j cross(r_j/|r_j|, r0_j/|r0_j|) > 0 the result is 2 * 3.1415926 - angle (EvoGym's
    literal, not 2 pi). As in EvoGym (Eigen's colwise normalized() divides by the norm), a
    point exactly at its COM makes its unit vector NaN: its cosine is then replaced (its
    weight is ~0), but its cross product is NaN, the sum is NaN and no reflection happens.

    The clamps and the reflection test are discontinuous, so states that differ by rounding
    can give results far apart (up to ~0.0045 rad when a point's cosine is within rounding of 1,
    e.g. at reset); the COM is therefore summed in Eigen's order (`eigen_mean`), which makes
    this agree with EvoGym on its own states to rounding.
    """
    valid = point_mask(points)
    r = points - eigen_mean(points)[:, None, :]
    r0 = initial - eigen_mean(initial)[:, None, :]
    m = np.sqrt(r[..., 0] * r[..., 0] + r[..., 1] * r[..., 1])
    m0 = np.sqrt(r0[..., 0] * r0[..., 0] + r0[..., 1] * r0[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        u = r / m[..., None]
        u0 = r0 / m0[..., None]
        cos = u[..., 0] * u0[..., 0] + u[..., 1] * u0[..., 1]
        cos = np.where(m * m0 < 1e-7, 0.99999, cos)
        cos = np.where(cos > 1.0, 0.99999, cos)
        cos = np.where(cos < -1.0, -0.99999, cos)
        weighted = np.where(valid, np.arccos(cos) * m0, 0.0).sum(axis=1)
        angle = weighted / np.where(valid, m0, 0.0).sum(axis=1)
        cross = np.where(valid, u[..., 0] * u0[..., 1] - u[..., 1] * u0[..., 0], 0.0).sum(axis=1)
    return np.where(cross > 0, 2 * EVOGYM_PI - angle, angle)


def _terrain_points(terrain: list[np.ndarray] | np.ndarray) -> np.ndarray:
    if isinstance(terrain, np.ndarray):
        return terrain
    return np.concatenate(list(terrain), axis=1)


def _sensing(robot: np.ndarray, terrain, sight_dist: int, sight_range: float, below: bool) -> np.ndarray:
    # EvoGym works in voxel units here (EvoSim.object_pos_at_time divides by 0.1), then scales
    robot_v = robot / VOXEL_SIZE
    terr_v = _terrain_points(terrain) / VOXEL_SIZE
    c = com(robot_v)  # (N, 2)
    tx, ty = terr_v[..., 0][:, None, :], terr_v[..., 1][:, None, :]  # (N, 1, T)
    cx, cy = c[:, 0][:, None, None], c[:, 1][:, None, None]
    offs = np.arange(-sight_dist, sight_dist + 1, dtype=np.float64)[None, :, None]
    in_view = (tx > cx - (sight_dist + 0.5)) & (tx < cx + (sight_dist + 0.5))
    side = (ty < cy) if below else (ty > cy)
    column = (tx > cx + (offs - 0.5)) & (tx < cx + (offs + 0.5))
    sel = in_view & side & column  # (N, 2d+1, T); NaN terrain points are never selected
    if below:
        elev = np.where(sel, ty, -np.inf).max(axis=2)
        elev = np.where(sel.any(axis=2), elev, c[:, 1:2] - sight_range)
        dist = c[:, 1:2] - elev
    else:
        elev = np.where(sel, ty, np.inf).min(axis=2)
        elev = np.where(sel.any(axis=2), elev, c[:, 1:2] + sight_range)
        dist = elev - c[:, 1:2]
    return np.clip(dist, 0, sight_range) * VOXEL_SIZE


def floor_distances(robot: np.ndarray, terrain, sight_dist: int, sight_range: float = 5) -> np.ndarray:
    """(N, 2 sight_dist + 1) ``BenchmarkBase.get_floor_obs(robot, terrain_list, sight_dist,
    sight_range)``: for each voxel column i = -sight_dist..sight_dist around the robot's COM
    (columns are the open intervals (com_x + i - 0.5, com_x + i + 0.5) in voxels, inside the
    window (com_x - sight_dist - 0.5, com_x + sight_dist + 0.5)), the distance from com_y down
    to the highest terrain point below com_y, clipped to [0, sight_range] voxels (sight_range
    where the column holds none), times 0.1.

    ``robot`` (N, P, 2) and ``terrain`` (N, T, 2) or a list of such arrays (the objects of
    EvoGym's ``terrain_list``, concatenated) in simulation units.
    """
    return _sensing(robot, terrain, sight_dist, sight_range, below=True)


def ceiling_distances(robot: np.ndarray, terrain, sight_dist: int, sight_range: float = 5) -> np.ndarray:
    """(N, 2 sight_dist + 1) ``BenchmarkBase.get_ceil_obs``: as `floor_distances`, upwards to the
    lowest terrain point above com_y."""
    return _sensing(robot, terrain, sight_dist, sight_range, below=False)
