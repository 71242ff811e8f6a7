"""Bodies read from files for training: one body (`read_body`, through `body_utils.load_robot`,
which owns the single-body formats: EvoGym's saved ``.npz``, a ``.npy`` or JSON matrix) or
several (`read_bodies`):

  * a JSON list whose items are matrices or {"structure": matrix, "connections": (2, k)};
  * an (N, h, w) ``.npy``;
  * a directory whose ``*.npz`` / ``*.npy`` / ``*.json`` files each hold one body, in name
    order (as EvoGym's ``generation_k/structure/`` directories);
  * a single-body file (one body).

Every body is checked (`bodies.body_problem`); every error is one ValueError naming the file.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bodies import body_problem
from .body_utils import load_robot

BODY_SUFFIXES = (".npz", ".npy", ".json")


@dataclass(frozen=True)
class BodyFile:
    structure: np.ndarray  # (h, w) int64 material codes, row 0 the top
    connections: np.ndarray | None  # (2, k) voxel index pairs, None: every neighbour
    name: str


def _checked(structure, connections, name: str) -> BodyFile:
    try:
        arr = np.asarray(structure)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: the body is not a matrix of material codes") from None
    problem = body_problem(arr)
    if problem is not None:
        raise ValueError(f"{name}: the body {problem}")
    if connections is not None:
        connections = np.asarray(connections)
        if connections.ndim != 2 or connections.shape[0] != 2:
            raise ValueError(f"{name}: the connections must be a (2, k) array, got shape {connections.shape}")
        connections = connections.astype(np.int64)
    return BodyFile(arr.astype(np.int64), connections, name)


def read_body(path) -> BodyFile:
    """One body from a file `body_utils.load_robot` reads."""
    robot, connections = load_robot(path)
    return _checked(robot, connections, str(path))


def _json_items(path: Path) -> list:
    try:
        items = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read a JSON list of bodies ({exc})") from None
    if not isinstance(items, list) or not items:
        raise ValueError(f"{path}: expected a non-empty JSON list of bodies")
    if all(isinstance(r, list) and all(isinstance(v, (int, float)) for v in r) for r in items):
        return [items]  # one matrix: one body
    return items


def read_bodies(path) -> list[BodyFile]:
    """Several bodies (see the module docstring)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in BODY_SUFFIXES)
        if not files:
            raise ValueError(f"{path}: no {', '.join(BODY_SUFFIXES)} body files in the directory")
        return [read_body(p) for p in files]
    if not path.is_file():
        raise ValueError(f"{path}: no such bodies file")
    suffix = path.suffix.lower()
    if suffix == ".json":
        out = []
        for i, item in enumerate(_json_items(path)):
            name = f"{path}[{i}]"
            if isinstance(item, dict):
                if "structure" not in item:
                    raise ValueError(f"{name}: a body object needs a 'structure' matrix")
                out.append(_checked(item["structure"], item.get("connections"), name))
            else:
                out.append(_checked(item, None, name))
        return out
    if suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"{path}: cannot read the array ({exc})") from None
        if arr.ndim == 2:
            return [_checked(arr, None, str(path))]
        if arr.ndim != 3:
            raise ValueError(f"{path}: expected an (N, h, w) array of bodies, got shape {arr.shape}")
        return [_checked(a, None, f"{path}[{i}]") for i, a in enumerate(arr)]
    return [read_body(path)]
