"""The NumPy reference of the shape tasks (`taichi_vox.envs.tasks.shape` declares them); the
kernel's hull is `taichi_vox.kernels.readback`'s ``hull_area``, the same march."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from taichi_vox.envs.constants import ROBOT_NAME as ROBOT, UNSTABLE_PENALTY

from .base import Observation, ReferenceTask, StepView
from .sensing import assemble_observation, point_mask, relative_positions


def convex_hull_area(points: np.ndarray) -> np.ndarray:
    """(N,) area of the convex hull of each environment's valid (non-NaN) points (N, P, 2).

    Gift wrapping, counter-clockwise from the lowest of the leftmost points (EvoGym starts from
    the first leftmost point in point order; the hull is the same): the next vertex is the point of smallest turn from the current edge's
    direction (the farthest of equal turns), found for every environment at once; the area is
    the shoelace sum over the vertices. At most P iterations."""
    valid = point_mask(points)
    N, P = valid.shape
    rows = np.arange(N)
    x = np.where(valid, points[..., 0], np.inf)
    y = np.where(valid & (x == x.min(axis=1, keepdims=True)), points[..., 1], np.inf)
    start = np.argmin(y, axis=1)  # the lowest of the leftmost points: a corner, never mid-edge
    cur = start.copy()
    direction = np.tile(np.array([0.0, -1.0]), (N, 1))  # every point is on the left of "down"
    area2 = np.zeros(N)
    done = valid.sum(axis=1) < 3  # fewer than three points: no area
    for _ in range(P + 1):
        if done.all():
            break
        p = points[rows, cur]  # (N, 2)
        v = points - p[:, None, :]
        cross = direction[:, None, 0] * v[..., 1] - direction[:, None, 1] * v[..., 0]
        dot = direction[:, None, 0] * v[..., 0] + direction[:, None, 1] * v[..., 1]
        turn = np.arctan2(cross, dot)
        turn = np.where(turn < 0, turn + 2 * np.pi, turn)
        dist2 = v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1]
        usable = valid & (dist2 > 0)
        turn = np.where(usable, turn, np.inf)
        best = turn.min(axis=1)
        tied = usable & (turn <= best[:, None] + 1e-12)
        nxt = np.argmax(np.where(tied, dist2, -1.0), axis=1)
        q = points[rows, nxt]
        step = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        area2 = np.where(done, area2, area2 + step)
        direction = np.where(done[:, None], direction, q - p)
        cur = np.where(done, cur, nxt)
        done = done | (nxt == start)
    # a march that did not close (only if rounding broke it) is closed to the start point
    open_ = ~done
    if open_.any():
        p, q = points[rows, cur], points[rows, start]
        area2 = np.where(open_, area2 + p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1], area2)
    return 0.5 * area2


def extent(points: np.ndarray, axis: int) -> np.ndarray:
    """(N,) max - min of the valid points' coordinate `axis` (0 = x, 1 = y)."""
    valid = point_mask(points)
    c = points[..., axis]
    return np.where(valid, c, -np.inf).max(axis=1) - np.where(valid, c, np.inf).min(axis=1)


def _observe(view: StepView) -> Observation:
    return Observation(*assemble_observation(relative_positions(view.after.pos[ROBOT])))


def _outcome(measure: Callable[[np.ndarray], np.ndarray], sign: float):
    def outcome(view: StepView) -> tuple[np.ndarray, np.ndarray]:
        m0, m1 = measure(view.before.pos[ROBOT]), measure(view.after.pos[ROBOT])
        reward = (m1 - m0) if sign > 0 else (m0 - m1)
        unstable = np.asarray(view.unstable, dtype=bool)
        return np.where(unstable, reward - UNSTABLE_PENALTY, reward), unstable.copy()
    return outcome


def _area10(points: np.ndarray) -> np.ndarray:
    return convex_hull_area(points) * 10


SHAPE_TASKS = {
    "AreaMaximizer-v0": ReferenceTask("AreaMaximizer-v0", _observe, _outcome(_area10, +1)),
    "AreaMinimizer-v0": ReferenceTask("AreaMinimizer-v0", _observe, _outcome(_area10, -1)),
    "WingspanMazimizer-v0": ReferenceTask("WingspanMazimizer-v0", _observe, _outcome(lambda p: extent(p, 0), +1)),
    "HeightMaximizer-v0": ReferenceTask("HeightMaximizer-v0", _observe, _outcome(lambda p: extent(p, 1), +1)),
}
