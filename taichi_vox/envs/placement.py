"""The one check where a world and its robots meet: a robot's bounding box must hold no world cell.

EvoGym refuses the robot in `EvoWorld.add_from_array` when any cell of the robot's bounding
box (its empty cells too) is already occupied, with the message `OVERLAP`. Every taichi_vox
entry point that puts a body into a world comes through here: `EvoWorld.add_object`, the
task worlds (`task_worlds.task_world` with a body) and `BatchSimulation.from_bodies` (which
`gymnasium.make`, `make_vec`, `evaluate`, `rollout_points`, the viewer and the CLI all use),
so an impossible set-up is refused with the same line everywhere instead of simulated.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from types import MappingProxyType

import numpy as np

from .constants import ROBOT_NAME
from .voxel_object import VOXEL

OVERLAP = "cannot add object {name} to world since it overlaps with an existing object"  # EvoGym's words


def overlap_error(name: str, detail: str = "") -> ValueError:
    """EvoGym's refusal of an overlapping object, with an optional taichi_vox detail after it."""
    return ValueError(OVERLAP.format(name=name) + (f" ({detail})" if detail else ""))


Occupied = Mapping[tuple[int, int], str]  # world cell (x, y) -> the name of the object holding it


def box_cells_taken(occupied: Occupied, x: int, y: int, width: int, height: int) -> list[tuple[int, int]]:
    """The occupied cells inside the box whose bottom-left cell is (x, y), sorted."""
    return sorted((cx, cy) for cx, cy in occupied if x <= cx < x + width and y <= cy < y + height)


def _taken_detail(occupied: Occupied, taken: list[tuple[int, int]]) -> str:
    owners = sorted({occupied[c] for c in taken})
    return (f"{len(taken)} cell(s) of object(s) {', '.join(map(repr, owners))}, first ({taken[0][0]}, {taken[0][1]})")


def check_box_free(occupied: Occupied, name: str, x: int, y: int, width: int, height: int,
                   world_name: str | None = None) -> None:
    """Refuse (EvoGym's message) an object `name` whose width x height box at (x, y) holds an occupied cell."""
    taken = box_cells_taken(occupied, x, y, width, height)
    if taken:
        where = f"world {world_name!r} " if world_name else "the world "
        raise overlap_error(name, f"{where}has {_taken_detail(occupied, taken)} inside its {width}x{height} "
                                  f"bounding box at cell ({x}, {y})")


@lru_cache(maxsize=64)
def world_cells(world) -> Occupied:
    """Every world cell (x, y) some object of `world` (an `envs.worlds.World`) occupies, in any of
    its placements (Catcher-v0's package and pegs move per episode), from the cells' corners,
    with the name of the object holding it."""
    terrain = world.terrain
    if terrain.n_cells == 0:
        return MappingProxyType({})
    owner = np.empty(terrain.n_points, dtype=object)
    for obj, (lo, hi) in zip(world.objects, world.point_ranges):
        owner[lo:hi] = obj.name
    layouts = [terrain.positions]
    if world.placements is not None:
        lo, hi = world.placed_points
        for block in world.placements:
            pos = terrain.positions.copy()
            pos[lo:hi] = block
            layouts.append(pos)
    names = owner[terrain.cell_corners[:, 0]]
    cells: dict[tuple[int, int], str] = {}
    for pos in layouts:
        corners = pos[terrain.cell_corners]  # (cells, 4, 2)
        lower_left = np.rint(corners.min(axis=1) / VOXEL).astype(np.int64)
        cells.update(zip(map(tuple, lower_left.tolist()), names))
    return MappingProxyType(cells)


def check_bodies_fit(world, bodies: Sequence[np.ndarray], origin: tuple[int, int]) -> None:
    """Refuse, as EvoGym's `add_from_array` does, any body whose bounding box at `origin`
    holds a cell of `world` (the first such body is named by its index when there are several)."""
    occupied = world_cells(world)
    if not occupied:
        return
    x, y = int(origin[0]), int(origin[1])
    seen: set[tuple[int, int]] = set()
    for i, body in enumerate(bodies):
        shape = tuple(np.shape(body))
        if shape in seen:
            continue
        seen.add(shape)
        height, width = shape
        taken = box_cells_taken(occupied, x, y, width, height)
        if taken:
            which = f"body {i}: " if len(bodies) > 1 else ""
            raise overlap_error(ROBOT_NAME, f"{which}world {world.name!r} has {_taken_detail(occupied, taken)} "
                                            f"inside the {height}x{width} body's bounding box at cell ({x}, {y})")
