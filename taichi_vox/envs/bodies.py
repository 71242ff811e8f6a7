"""Checks on user-supplied bodies (material matrices), shared by evaluation and evolution."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

MAX_BODY_SIDE = 10
N_MATERIALS = 5  # robot materials 0..4; 5 (fixed) is terrain-only


def is_connected(body: np.ndarray) -> bool:
    """True when the non-empty cells form one 4-connected component (and there is at least one)."""
    filled = np.asarray(body) != 0
    cells = list(zip(*np.nonzero(filled)))
    if not cells:
        return False
    seen = {cells[0]}
    stack = [cells[0]]
    H, W = filled.shape
    while stack:
        r, c = stack.pop()
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= rr < H and 0 <= cc < W and filled[rr, cc] and (rr, cc) not in seen:
                seen.add((rr, cc))
                stack.append((rr, cc))
    return len(seen) == len(cells)


def has_actuator(body: np.ndarray) -> bool:
    """True when some cell holds an actuator (material 3, horizontal, or 4, vertical)."""
    return bool(np.isin(np.asarray(body), (3, 4)).any())


def body_problem(body) -> str | None:
    """Describe why `body` cannot be simulated, or return None when it can."""
    try:
        arr = np.asarray(body)
    except (ValueError, TypeError):  # ragged nested lists
        return "must be a 2-D matrix of material codes (its rows differ in length or hold non-numbers)"
    if arr.ndim != 2:
        return f"must be a 2-D matrix, got {arr.ndim} dimension(s)"
    if arr.size == 0:
        return "is empty (zero-size matrix)"
    if arr.dtype.kind not in "iub":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            pass
        else:
            return f"must hold integer material codes, got dtype {arr.dtype}"
    outside = (arr < 0) | (arr >= N_MATERIALS)  # before any cast, so a huge code is reported as itself
    if outside.any():
        bad = sorted({v.item() for v in arr[outside][:5]})
        return f"has material codes {bad} outside 0..{N_MATERIALS - 1}"
    arr = arr.astype(np.int64)
    if arr.shape[0] > MAX_BODY_SIDE or arr.shape[1] > MAX_BODY_SIDE:
        return f"is {arr.shape[0]}x{arr.shape[1]}, larger than {MAX_BODY_SIDE}x{MAX_BODY_SIDE}"
    if not (arr != 0).any():
        return "is empty (no non-empty voxel)"
    if not is_connected(arr):
        return "is not 4-connected"
    if not has_actuator(arr):
        return "has no actuator (material 3 or 4)"
    return None


def validate_bodies(bodies: Sequence) -> list[np.ndarray]:
    """Return the bodies as int64 arrays, or raise ValueError naming the first bad one."""
    if isinstance(bodies, np.ndarray) and bodies.ndim == 2:
        raise ValueError("bodies must be a sequence of 2-D matrices; wrap a single body in a list")
    if isinstance(bodies, (str, bytes, dict)) or not hasattr(bodies, "__iter__"):
        raise ValueError(f"bodies must be a sequence of 2-D matrices, got {type(bodies).__name__}")
    out = []
    for i, body in enumerate(bodies):
        problem = body_problem(body)
        if problem is not None:
            raise ValueError(f"body {i} {problem}")
        out.append(np.asarray(body).astype(np.int64))
    if not out:
        raise ValueError("no bodies given")
    return out
