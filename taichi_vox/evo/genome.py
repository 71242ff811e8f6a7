"""Genome operators: body validity, body mutation, random bodies, controller mutation.

A body is an int matrix (materials 0 empty, 1 rigid, 2 soft, 3/4 actuators); a controller
genome is one row of a float64 torch weight tensor (zero columns for the fixed controller).
Bodies use a numpy Generator; weights use a torch Generator.
"""
from __future__ import annotations

import numpy as np
import torch

N_MATERIALS = 5
ACTUATORS = (3, 4)
MIN_FILL = 0.2  # at least 20% of the cells filled
MIN_ACTUATORS = 2
MAX_SWEEPS = 100_000  # safety net: a valid body is normally reached within a few dozen sweeps


def _connected(filled: np.ndarray) -> bool:
    """True when the filled cells form one non-empty 4-connected component."""
    cells = np.argwhere(filled)
    if len(cells) == 0:
        return False
    H, W = filled.shape
    seen = np.zeros_like(filled, dtype=bool)
    r0, c0 = cells[0]
    seen[r0, c0] = True
    stack = [(int(r0), int(c0))]
    count = 1
    while stack:
        r, c = stack.pop()
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= rr < H and 0 <= cc < W and filled[rr, cc] and not seen[rr, cc]:
                seen[rr, cc] = True
                count += 1
                stack.append((rr, cc))
    return count == len(cells)


def body_is_valid(body: np.ndarray) -> bool:
    """Valid body: 4-connected, >= 20% of cells filled, >= 2 actuator voxels (3 or 4)."""
    body = np.asarray(body)
    filled = body != 0
    n_filled = int(filled.sum())
    if n_filled < MIN_FILL * body.size - 1e-9:
        return False
    if int(np.isin(body, ACTUATORS).sum()) < MIN_ACTUATORS:
        return False
    return _connected(filled)


def is_bottom_left(body: np.ndarray) -> bool:
    """True when the bottom row and the left column each hold a non-empty voxel."""
    body = np.asarray(body)
    return bool((body[-1] != 0).any() and (body[:, 0] != 0).any())


def shift_bottom_left(body: np.ndarray) -> np.ndarray:
    """Translate the voxels so no bottom row and no left column is empty (same shape)."""
    body = np.asarray(body)
    filled = body != 0
    if not filled.any():
        return body.copy()
    rows = np.nonzero(filled.any(axis=1))[0]
    cols = np.nonzero(filled.any(axis=0))[0]
    top, bottom, left, right = rows[0], rows[-1], cols[0], cols[-1]
    H, _ = body.shape
    out = np.zeros_like(body)
    h, w = bottom - top + 1, right - left + 1
    out[H - h:, :w] = body[top:bottom + 1, left:right + 1]
    return out


def _sweep(body: np.ndarray, rng: np.random.Generator, rate: float) -> None:
    """One mutation sweep in place, cells in row-major order.

    Each cell changes with probability `rate` to a uniformly chosen different material; a
    change is kept only when the body stays (or, from empty, becomes) connected. The body must
    be connected or empty on entry (then adding a voxel keeps it connected iff the voxel touches
    it, and only removals need a connectivity search).
    """
    H, W = body.shape
    flips = rng.random((H, W)) < rate
    offsets = rng.integers(1, N_MATERIALS, size=(H, W))  # new = (old + offset) % 5, offset 1..4
    filled = body != 0
    n_filled = int(filled.sum())
    for r, c in zip(*np.nonzero(flips)):
        old = int(body[r, c])
        new = (old + int(offsets[r, c])) % N_MATERIALS
        if old != 0 and new != 0:  # material swap: connectivity unchanged
            body[r, c] = new
            continue
        if old == 0:  # adding a voxel: connected iff it touches the body (or the body is empty)
            touches = n_filled == 0 or any(
                0 <= rr < H and 0 <= cc < W and filled[rr, cc]
                for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1))
            )
            if touches:
                body[r, c] = new
                filled[r, c] = True
                n_filled += 1
            continue
        # removing a voxel: keep only if the rest is still one non-empty component
        filled[r, c] = False
        if _connected(filled):
            body[r, c] = 0
            n_filled -= 1
        else:
            filled[r, c] = True


def mutate_body(parent: np.ndarray, rng: np.random.Generator, rate: float = 0.1) -> np.ndarray:
    """Mutated copy of `parent`: sweeps until valid and different from it, then bottom-left.

    The comparison with the parent is made after the bottom-left shift, so a mere translation
    of the parent does not count as a new body.
    """
    parent = np.asarray(parent, dtype=np.int64)
    if parent.ndim != 2 or parent.min() < 0 or parent.max() >= N_MATERIALS:
        raise ValueError(f"parent body must be a 2-D matrix of materials 0..4, got {parent!r}")
    if (parent != 0).any() and not _connected(parent != 0):
        raise ValueError("parent body must be 4-connected (or all empty)")
    body = parent.copy()
    for _ in range(MAX_SWEEPS):
        _sweep(body, rng, rate)
        if body_is_valid(body):
            child = shift_bottom_left(body)
            if not np.array_equal(child, parent):
                return child
    raise RuntimeError(f"body mutation found no valid new body in {MAX_SWEEPS} sweeps")


def random_body(size: int, rng: np.random.Generator, rate: float = 0.1) -> np.ndarray:
    """A random valid body: the body mutation applied to an all-empty size x size grid."""
    return mutate_body(np.zeros((size, size), dtype=np.int64), rng, rate)


def mutate_weights(weights: torch.Tensor, generator: torch.Generator, sigma: float = 0.1) -> torch.Tensor:
    """Copy of a weight row with N(0, sigma) noise (sigma = standard deviation) on every entry."""
    if weights.numel() == 0:
        return weights.clone()
    noise = torch.randn(weights.shape, generator=generator, dtype=weights.dtype)
    return weights + sigma * noise
