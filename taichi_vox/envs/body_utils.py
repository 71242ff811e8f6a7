"""EvoGym's body utilities under EvoGym's names, so that code written against `evogym.utils`
ports by changing the import::

    from evogym import sample_robot, is_connected            # before
    from taichi_vox.envs.body_utils import sample_robot, is_connected  # after

Names, parameters, defaults, return types, shapes and dtypes follow EvoGym 2.0.0:

- `VOXEL_TYPES`: material name -> code (EMPTY 0, RIGID 1, SOFT 2, H_ACT 3, V_ACT 4, FIXED 5).
- `BASELINE_ENV_NAMES`: the 32 task ids, in EvoGym's order (a list, as EvoGym's).
- `get_uniform(x)`: float64 array of `x` entries equal to 1/x.
- `draw(pd)`: an index drawn with probability `pd[i] / sum(pd)`.
- `sample_robot(robot_shape, pd=None)`: `(robot, connections)`. Every cell is drawn independently
  from `pd` (by default relative weights 0.6 for empty and 0.2 for each of the four robot
  materials, i.e. 3/7 empty and 1/7 each); the whole matrix is redrawn until it is 4-connected
  and holds an actuator. `robot` is a float64 matrix of shape `robot_shape`; `connections` is
  `get_full_connectivity(robot)`.
- `is_connected(robot)`: the non-empty cells form one 4-connected component (False when there
  is no non-empty cell). `has_actuator(robot)`: some cell is 3 or 4.
- `get_full_connectivity(robot)`: every pair of 4-adjacent non-empty cells as a `(2, k)` int64
  array of indices into `robot.flatten()` (row * W + col). Cells are visited in row-major
  order and each emits its right neighbour's pair, then its lower neighbour's, so pairs are
  (smaller, larger). With no pair, EvoGym returns a float64 `(2, 0)` array, and so does this.

Randomness. Like EvoGym, `draw` and `sample_robot` take their uniforms from Python's global
`random` module (one `random.random()` per cell, row-major, EvoGym's `random.uniform(0, 1)`),
with the same inverse-CDF rule (the first index whose running sum of the normalised weights
reaches the uniform), so after `random.seed(s)` they return the same bodies as EvoGym. Both also
accept a keyword-only `rng: numpy.random.Generator`: the uniforms then come from `rng.random()`
and the global state is not touched -- same distribution, reproducible without global seeding.

Differences from EvoGym, all at its edges:

- Bad arguments raise `InvalidArgumentError`, a subclass of both `ValueError` and
  `AssertionError`, where EvoGym uses `assert` (skipped under `python -O`) or `ValueError`;
  `except` clauses written for either still catch it. Weights must be a finite 1-D array-like
  (lists and tuples accepted; EvoGym requires an ndarray in `sample_robot` and rejects tuples in
  `draw`); NaN or infinite weights are refused instead of yielding `None`.
- `sample_robot` refuses a shape with a zero or negative side, and a `pd` under which no
  actuator can ever be drawn, where EvoGym would loop forever.
- `draw` never returns an index of weight zero, and always returns an int. EvoGym returns
  index 0 when the uniform is exactly 0.0 even if `pd[0] == 0` (probability 2**-53), and `None`
  when rounding leaves the running sum below the uniform (`sample_robot` then stores NaN in the
  body); here those cases give the first, respectively last, index of positive weight.
- `is_connected` runs an iterative search, so large bodies do not hit Python's recursion limit.
- Inputs may be any array-like (nested lists too); EvoGym needs ndarrays.

Loading saved bodies. `load_robot(path)` (not an EvoGym name: EvoGym's scripts call `np.load`
themselves) reads a body as EvoGym's examples save one, ``np.savez(path, robot, connectivity)``
(arrays ``arr_0`` and ``arr_1``), or an ``.npz`` with named arrays (``structure``/``body``/``robot``
and ``connections``/``connectivity``), a ``.npy`` matrix or a JSON matrix (``[[3, 3], ...]`` or
``{"body": ..., "connections": ...}``). It returns ``(robot, connections)`` as `sample_robot` does:
a float64 body, and the saved connections or `get_full_connectivity(robot)` when none are saved.

The helpers are the package's own: `is_connected` and `has_actuator` live in `envs.bodies`
(which the body checks of `evaluate` use), the connection list in `envs.voxel_object`
(`full_connections`, which the builder uses); this module only adapts names and edge cases.
"""
from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Optional, Tuple

import numpy as np

from . import bodies as _bodies
from .tasks.registry import EVOGYM_ORDER
from .voxel_object import ACT_H, ACT_V, EMPTY, FIXED, RIGID, SOFT, full_connections

__all__ = [
    "VOXEL_TYPES",
    "BASELINE_ENV_NAMES",
    "InvalidArgumentError",
    "get_uniform",
    "draw",
    "sample_robot",
    "is_connected",
    "has_actuator",
    "get_full_connectivity",
    "load_robot",
]

VOXEL_TYPES = {
    "EMPTY": EMPTY,
    "RIGID": RIGID,
    "SOFT": SOFT,
    "H_ACT": ACT_H,
    "V_ACT": ACT_V,
    "FIXED": FIXED,
}

BASELINE_ENV_NAMES = list(EVOGYM_ORDER)  # EvoGym's own list (a task added here is not in it)

_N_ROBOT_MATERIALS = 5  # sample_robot draws materials 0..4


class InvalidArgumentError(ValueError, AssertionError):
    """A bad argument; catchable as ValueError or as AssertionError (what EvoGym's asserts raise)."""


def get_uniform(x: int) -> np.ndarray:
    """Uniform distribution over `x` outcomes: a float64 array of `x` entries 1/x (x must be > 0)."""
    if not x > 0:
        raise InvalidArgumentError(f"Invalid size {x} for uniform distribution. Must be positive.")
    return np.ones(x) / x


def _weights(pd) -> np.ndarray:
    """Validated weights, normalised to sum 1 (EvoGym's arithmetic: divide by the plain sum)."""
    w = np.array(pd, dtype=np.float64)  # a copy: the caller's array is never changed
    if w.ndim != 1 or w.size == 0:
        raise InvalidArgumentError(
            f"Invalid probability distribution {pd}: must be a 1-D sequence with at least one element."
        )
    if not np.all(np.isfinite(w)):
        raise InvalidArgumentError(f"Invalid probability distribution {pd}: entries must be finite.")
    if not np.all(w >= 0):
        raise InvalidArgumentError(f"Invalid probability distribution {pd}: entries must be non-negative.")
    total = w.sum()
    if not total > 0:
        raise InvalidArgumentError(f"Invalid probability distribution {pd}: entries must sum to a non-zero value.")
    return w / total


def _uniforms(n: int, rng: Optional[np.random.Generator]) -> np.ndarray:
    """`n` uniforms in [0, 1): from `rng`, or one `random.random()` each from Python's global state."""
    if rng is None:
        return np.array([random.random() for _ in range(n)], dtype=np.float64)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {type(rng).__name__}")
    return rng.random(n)


def _pick(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse CDF: for each uniform, the first index whose running sum of `p` is >= it."""
    cum = np.cumsum(p)  # sequential sums, bit-identical to EvoGym's running total
    idx = np.searchsorted(cum, u, side="left")
    positive = np.flatnonzero(p > 0)
    idx = np.where(idx >= p.size, positive[-1], idx)  # running sum rounded below the uniform
    idx = np.where(p[idx] > 0, idx, positive[0])  # only at u == 0 with leading zero weights
    return idx


def draw(pd, *, rng: Optional[np.random.Generator] = None) -> int:
    """Index `i` drawn with probability `pd[i] / sum(pd)`.

    `pd` holds relative, non-negative weights (at least one, not all zero). The uniform comes
    from Python's global `random` (as in EvoGym) unless a numpy Generator is passed as `rng`.
    """
    p = _weights(pd)
    return int(_pick(p, _uniforms(1, rng))[0])


def sample_robot(
    robot_shape: Tuple[int, int],
    pd: Optional[np.ndarray] = None,
    *,
    rng: Optional[np.random.Generator] = None,
) -> Tuple[np.ndarray, np.ndarray]:
    """A random valid body of shape `robot_shape` = (h, w) and its full connection list.

    Each cell is drawn independently from `pd`, the relative weights of (empty, rigid, soft,
    h_act, v_act); by default 0.6, 0.2, 0.2, 0.2, 0.2. The body is redrawn until it is
    4-connected and holds an actuator. Returns `(robot, get_full_connectivity(robot))`, the body
    as a float64 matrix. Raises ValueError when `pd` cannot produce an actuator. Uniforms come
    from Python's global `random` (as in EvoGym) unless a numpy Generator is passed as `rng`.
    """
    try:
        shape = tuple(int(s) for s in robot_shape)
    except TypeError:
        raise InvalidArgumentError(f"robot_shape must be a pair (h, w), got {robot_shape!r}") from None
    if len(shape) != 2 or min(shape) <= 0:
        raise InvalidArgumentError(f"robot_shape must be a pair (h, w) of positive sizes, got {robot_shape!r}")

    if pd is None:
        weights = get_uniform(_N_ROBOT_MATERIALS)
        weights[EMPTY] = 0.6
    else:
        weights = np.array(pd, dtype=np.float64)
        if weights.shape != (_N_ROBOT_MATERIALS,):
            raise InvalidArgumentError(f"Invalid probability distribution {pd}. Must have shape (5,).")
    p = _weights(weights)

    # Which materials can come out of `_pick` at all: a positive step of the running sum
    # that starts below 1 (uniforms are < 1).
    cum = np.cumsum(p)
    before = np.concatenate(([0.0], cum[:-1]))
    reachable = (cum > before) & (before < 1.0)
    if not (reachable[ACT_H] or reachable[ACT_V]):
        raise ValueError(f"Invalid probability distribution {pd}. Must have a non-zero probability of sampling an actuator.")

    n = shape[0] * shape[1]
    while True:
        robot = _pick(p, _uniforms(n, rng)).reshape(shape).astype(np.float64)
        if _bodies.is_connected(robot) and _bodies.has_actuator(robot):
            return robot, get_full_connectivity(robot)


def is_connected(robot: np.ndarray) -> bool:
    """True when the non-empty cells form one 4-connected component (False if there are none)."""
    return _bodies.is_connected(robot)


def has_actuator(robot: np.ndarray) -> bool:
    """True when some cell is an actuator (3 or 4)."""
    return _bodies.has_actuator(robot)


def get_full_connectivity(robot: np.ndarray) -> np.ndarray:
    """Every pair of 4-adjacent non-empty cells, as a (2, k) array of flat indices (row * W + col).

    Row-major over the cells, each cell's right-neighbour pair before its lower-neighbour pair;
    int64, or EvoGym's float64 (2, 0) array when there is no pair.
    """
    conn = full_connections(robot)
    if conn.shape[1] == 0:
        return np.empty((0, 2)).T
    return conn


_BODY_KEYS = ("structure", "body", "robot")
_CONNECTION_KEYS = ("connections", "connectivity")


def _pick_array(arrays: dict, keys: tuple[str, ...], positional: str):
    for k in keys + (positional,):
        if k in arrays:
            return arrays[k]
    return None


def load_robot(path) -> Tuple[np.ndarray, np.ndarray]:
    """`(robot, connections)` from a saved body: EvoGym's ``.npz`` (``np.savez(path, robot,
    connectivity)``), an ``.npz`` with named arrays, a ``.npy`` matrix or a JSON matrix.

    Without saved connections, the full connectivity of the body. Raises ValueError (one line,
    naming the file) for a missing file, an unknown suffix, or arrays of the wrong shape.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidArgumentError(f"{path}: no such body file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            body = _pick_array(arrays, _BODY_KEYS, "arr_0")
            connections = _pick_array(arrays, _CONNECTION_KEYS, "arr_1")
            if body is None:
                raise InvalidArgumentError(
                    f"{path}: no body array (expected arr_0 as EvoGym saves it, or one of {', '.join(_BODY_KEYS)}; "
                    f"found {', '.join(arrays) or 'none'})")
        elif suffix == ".npy":
            body, connections = np.load(path, allow_pickle=False), None
        elif suffix == ".json":
            data = json.loads(path.read_text())
            if isinstance(data, dict):
                body = next((data[k] for k in _BODY_KEYS if k in data), None)
                connections = next((data[k] for k in _CONNECTION_KEYS if k in data), None)
                if body is None:
                    raise InvalidArgumentError(f"{path}: no body matrix (expected one of {', '.join(_BODY_KEYS)})")
            else:
                body, connections = data, None
        else:
            raise InvalidArgumentError(f"{path}: unknown body file type {suffix or '(none)'}: expected .npz, .npy or .json")
    except (OSError, ValueError) as exc:
        if isinstance(exc, InvalidArgumentError):
            raise
        raise InvalidArgumentError(f"{path}: cannot read a body ({exc})") from None
    try:
        robot = np.asarray(body, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"{path}: the body is not a numeric matrix") from None
    if robot.ndim != 2 or robot.size == 0:
        raise InvalidArgumentError(f"{path}: the body must be a non-empty 2-D matrix, got shape {robot.shape}")
    if connections is None:
        return robot, get_full_connectivity(robot)
    try:
        conn = np.asarray(connections, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"{path}: the connections are not a numeric (2, k) array") from None
    if conn.ndim != 2 or conn.shape[0] != 2:
        raise InvalidArgumentError(f"{path}: the connections must be a (2, k) array, got shape {conn.shape}")
    if conn.size and (not np.all(np.isfinite(conn)) or np.any(conn != np.round(conn))
                      or conn.min() < 0 or conn.max() >= robot.size):
        raise InvalidArgumentError(f"{path}: the connections must be cell indices in 0..{robot.size - 1}")
    return robot, conn.astype(np.int64) if conn.size else np.empty((0, 2)).T
