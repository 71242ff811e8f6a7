"""The one check where a world and its robots meet: a robot's bounding box must hold no world cell.

EvoGym refuses the robot in `EvoWorld.add_from_array` when any cell of the robot's bounding
box (its empty cells too) is already occupied, with the message `OVERLAP`. Every taichi_vox
entry point that puts a body into a world comes through here: `EvoWorld.add_object`, the
task worlds (`task_worlds.task_world` with a body) and `BatchSimulation.from_bodies` (which
`gymnasium.make`, `make_vec`, `evaluate`, `rollout_points`, the viewer and the CLI all use),
so an impossible set-up is refused with the same line everywhere instead of simulated.
"""
from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from .constants import ROBOT_NAME
from .voxel_object import VOXEL

OVERLAP = "cannot add object {name} to world since it overlaps with an existing object"  # EvoGym's words


def overlap_error(name: str, detail: str = "") -> ValueError:
    """EvoGym's refusal of an overlapping object, with an optional taichi_vox detail after it."""
    return ValueError(OVERLAP.format(name=name) + (f" ({detail})" if detail else ""))


def box_cells_taken(occupied: set[tuple[int, int]], x: int, y: int, width: int, height: int) -> list[tuple[int, int]]:
    """The occupied cells inside the box whose bottom-left cell is (x, y), sorted."""
    return sorted((cx, cy) for cx, cy in occupied if x <= cx < x + width and y <= cy < y + height)


def check_box_free(occupied: set[tuple[int, int]], name: str, x: int, y: int, width: int, height: int,
                   world_name: str | None = None) -> None:
    """Refuse (EvoGym's message) an object `name` whose width x height box at (x, y) holds an occupied cell."""
    taken = box_cells_taken(occupied, x, y, width, height)
    if taken:
        where = f"world {world_name!r} " if world_name else "the world "
        raise overlap_error(name, f"{where}has {len(taken)} cell(s) inside its {width}x{height} bounding box at "
                                  f"cell ({x}, {y}), first ({taken[0][0]}, {taken[0][1]})")


@lru_cache(maxsize=64)
def world_cells(world) -> frozenset[tuple[int, int]]:
    """Every world cell (x, y) some object of `world` (an `envs.worlds.World`) occupies, in any of
    its placements (Catcher-v0's package and pegs move per episode), from the cells' corners."""
    terrain = world.terrain
    if terrain.n_cells == 0:
        return frozenset()
    layouts = [terrain.positions]
    if world.placements is not None:
        lo, hi = world.placed_points
        for block in world.placements:
            pos = terrain.positions.copy()
            pos[lo:hi] = block
            layouts.append(pos)
    cells: set[tuple[int, int]] = set()
    for pos in layouts:
        corners = pos[terrain.cell_corners]  # (cells, 4, 2)
        lower_left = np.rint(corners.min(axis=1) / VOXEL).astype(np.int64)
        cells.update(map(tuple, lower_left.tolist()))
    return frozenset(cells)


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
            raise overlap_error(ROBOT_NAME, f"{which}world {world.name!r} has {len(taken)} cell(s) inside the "
                                            f"{height}x{width} body's bounding box at cell ({x}, {y}), first "
                                            f"({taken[0][0]}, {taken[0][1]})")
