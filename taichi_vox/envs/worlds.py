"""Worlds as the kernels see them: every non-robot object of an EvoGym world, merged.

A world is a set of named objects (terrain, packages, beams, blocks, pegs ...), each built
with EvoGym's rules (``voxel_object``). EvoGym simulates them in the order robots first, then
the other objects by ascending name (``EvoSim._init_world_items``), and it makes one simulated
object per connected component of a named object: two cells of the same component contact
each other twice (self-contact), cells of different components once (spec section 4). The
kernels take all world objects as one merged "terrain" -- points, springs and cells
concatenated in that order -- plus the component index of every cell.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from .constants import ROBOT_NAME
from .task_worlds import (CATCHER_DEFAULT_OFFSETS, CATCHER_DX_RANGE, CATCHER_DY_RANGE, catcher_objects,
                          placed_spec, task_world)
from .tasks import registry
from .tasks.base import Task
from .voxel_object import ACT_H, ACT_V, VoxelObject, build_voxel_object, connected_components
from .world_file import WorldSpec

EPISODE_STEPS = 500


@dataclass(frozen=True)
class PlacedObject:
    """One named world object, built at its place."""

    name: str
    body: VoxelObject


@dataclass(frozen=True, eq=False)  # compared (and cached) by identity
class World:
    """The world objects around a robot, where the robot starts, and the goal line on COM x.

    ``terrain`` is every object merged in EvoGym's simulation order; ``point_ranges[k]`` is
    object k's slice of the merged points (EvoGym's point order within the object), and
    ``cell_component`` numbers the simulated objects (connected components) of the merged
    cells from 0.

    A world may start its instances from different placements of some objects (Catcher-v0's
    package and pegs): ``placements[k]`` holds the initial positions of the merged points
    ``placed_points`` = [lo, hi) in placement k, ``placement_keys[k]`` names it (Catcher's
    (dx, dy)); the topology is the same in every placement. ``terrain`` is placement
    ``default_placement``.
    """

    name: str
    objects: tuple[PlacedObject, ...]
    robot_origin: tuple[int, int]  # world cell of the body's bottom-left cell
    goal_x: float
    terrain: VoxelObject
    point_ranges: tuple[tuple[int, int], ...]
    cell_component: np.ndarray
    placements: np.ndarray | None = None  # (K, hi - lo, 2)
    placed_points: tuple[int, int] = (0, 0)
    placement_keys: tuple = ()
    default_placement: int = 0

    def placement_index(self, key) -> int:
        """The placement named `key`; ValueError naming the valid ones."""
        key = tuple(int(v) for v in key)
        if key not in self.placement_keys:
            raise ValueError(f"world {self.name!r} has no placement {key!r}: expected one of {self.placement_keys}")
        return self.placement_keys.index(key)

    @property
    def soft_terrain(self) -> bool:
        """True when some world point moves (per-instance terrain state is then needed)."""
        return bool((~self.terrain.fixed).any())

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def object_points(self, name: str) -> slice:
        """Slice of the merged terrain points that belong to object `name`."""
        for o, (lo, hi) in zip(self.objects, self.point_ranges):
            if o.name == name:
                return slice(lo, hi)
        raise KeyError(f"world {self.name!r} has no object {name!r} (objects: {', '.join(self.object_names)})")


def cell_components(obj: VoxelObject) -> np.ndarray:
    """Connected-component label of every cell, through shared sides (= connections).

    Connected cells share their common side edge (spec section 1.4), unconnected neighbours
    do not, so sharing a side edge is exactly EvoGym's connectivity. Labels follow the scan
    order of each component's first cell, as EvoGym creates its simulated objects.
    """
    sides = obj.cell_sides.reshape(-1)
    cells = np.repeat(np.arange(obj.n_cells), 4)
    order = np.argsort(sides, kind="stable")
    sides, cells = sides[order], cells[order]
    shared = sides[1:] == sides[:-1]  # a side edge listed by two cells joins them
    pairs = np.stack([cells[:-1][shared], cells[1:][shared]], axis=1)
    return connected_components(obj.n_cells, pairs).astype(np.int32)


def merge_objects(bodies: Sequence[VoxelObject]) -> tuple[VoxelObject, list[tuple[int, int]]]:
    """Concatenate objects into one index space (points, edges, cells), in the given order."""
    if not bodies:
        raise ValueError("a world needs at least one object")
    p_off = np.cumsum([0] + [b.n_points for b in bodies])
    e_off = np.cumsum([0] + [b.n_edges for b in bodies])
    c_off = np.cumsum([0] + [b.n_cells for b in bodies])

    def cat(field, shift=None):
        parts = [getattr(b, field) if shift is None else getattr(b, field) + shift[k]
                 for k, b in enumerate(bodies)]
        return np.concatenate(parts)

    merged = VoxelObject(
        grid=np.zeros((0, 0), dtype=np.int64),
        origin=(0, 0),
        positions=cat("positions"),
        fixed=cat("fixed"),
        edges=cat("edges", p_off),
        rest_length=cat("rest_length"),
        stiffness=cat("stiffness"),
        cell_type=cat("cell_type"),
        cell_rc=cat("cell_rc"),
        cell_corners=cat("cell_corners", p_off),
        cell_sides=cat("cell_sides", e_off),
        side_surface=cat("side_surface"),
        side_ends=cat("side_ends", p_off),
        actuator_cells=cat("actuator_cells", c_off),
        actuator_edges=cat("actuator_edges", e_off),
    )
    return merged, [(int(p_off[k]), int(p_off[k + 1])) for k in range(len(bodies))]


def make_world(name: str, objects: Sequence[tuple[str, VoxelObject]], robot_origin: tuple[int, int],
               goal_x: float = math.inf) -> World:
    """A world from named, built objects (any order: they are put in EvoGym's)."""
    names = [n for n, _ in objects]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"world {name!r}: duplicate object names {dup}")
    if ROBOT_NAME in names:
        raise ValueError(f"world {name!r}: the name {ROBOT_NAME!r} is reserved for the robot")
    for n, body in objects:
        if np.isin(body.cell_type, (ACT_H, ACT_V)).any():
            raise ValueError(f"world {name!r}: object {n!r} has actuator cells; EvoGym would make it a "
                             "second robot, which taichi_vox does not simulate")
    ordered = sorted(objects, key=lambda item: item[0])
    terrain, ranges = merge_objects([b for _, b in ordered])
    comps, base = [], 0
    for _, body in ordered:
        lab = cell_components(body)
        comps.append(lab + base)
        base += int(lab.max()) + 1 if len(lab) else 0
    return World(name, tuple(PlacedObject(n, b) for n, b in ordered), tuple(robot_origin), float(goal_x),
                 terrain, tuple(ranges), np.concatenate(comps).astype(np.int32))


def world_from_spec(spec: WorldSpec, robot_origin: tuple[int, int], goal_x: float = math.inf) -> World:
    """Build every object of a world description (its robot, if it holds one, is refused:
    robots are given per instance)."""
    robots = [o.name for o in spec.objects if o.is_robot]
    if robots:
        raise ValueError(f"world {spec.name!r}: object(s) {robots} have actuator cells; give the robot's "
                         "body to the simulation instead of placing it in the world")
    objects = [(o.name, build_voxel_object(o.grid, o.origin, o.connections)) for o in spec.objects]
    return make_world(spec.name, objects, robot_origin, goal_x)


# the paper's worlds, from the task registry: short name -> (EvoGym task id, goal line on the
# robot's COM x, the task's goal_x rule: 99 voxels on Walker-v0, 60 on BridgeWalker-v0)
PAPER_WORLDS = {name: (task_id, registry.get_task(task_id).rule.values["goal_x"])
                for name, task_id in registry.PAPER_WORLDS.items()}


@lru_cache(maxsize=None)
def get_world(name: str) -> World:
    """A world by name: the paper's short names ('walker', 'bridge', with their goal lines)
    or any EvoGym task id ('Carrier-v0', ...; Catcher-v0 with its default placement)."""
    if name in PAPER_WORLDS:
        task_id, goal_x = PAPER_WORLDS[name]
        spec, origin = task_world(task_id)
        world = world_from_spec(spec, origin, goal_x)
        return replace(world, name=name)
    if registry.has_task(name):
        return world_from_spec(*task_world(name))
    raise ValueError(f"unknown env {name!r}: expected one of {', '.join(PAPER_WORLDS)} or an EvoGym task id "
                     f"({', '.join(registry.task_ids())})")


def task_world_model(task_id: str | Task, catcher_offsets: tuple[int, int] | None = None) -> World:
    """The world of an EvoGym task; Catcher-v0's with its package and pegs at `catcher_offsets`,
    or, without, with every placement EvoGym draws (`World.placements`). A `Task` that is not
    the registered one of its id (one declared with its own placement) is built from its own."""
    if isinstance(task_id, Task):
        registered = registry.get_task(task_id.task_id) if registry.has_task(task_id.task_id) else None
        if task_id.world is not None and (registered is None or task_id.world != registered.world):
            offsets = CATCHER_DEFAULT_OFFSETS if catcher_offsets is None else tuple(int(v) for v in catcher_offsets)
            return world_from_spec(*task_world(task_id, catcher_offsets=offsets))
        task_id = task_id.task_id
    if task_id != "Catcher-v0":
        return get_world(task_id)
    if catcher_offsets is None:
        return catcher_placements_world()
    return _catcher_world(tuple(int(v) for v in catcher_offsets))


@lru_cache(maxsize=64)
def _catcher_world(offsets: tuple[int, int]) -> World:
    return world_from_spec(*task_world("Catcher-v0", catcher_offsets=offsets))


@lru_cache(maxsize=None)
def catcher_placements_world() -> World:
    """Catcher-v0's world with every placement of its package and pegs that EvoGym draws (dx in
    -6..4, dy in 0..5), so that environments with different draws share one batch. Each
    placement's points are built as EvoGym's constructor builds them (cell origins shifted),
    so each equals the world built at that offset bit for bit."""
    base = _catcher_world(CATCHER_DEFAULT_OFFSETS)
    placed = [o.name for o in catcher_objects()]
    ranges = [base.object_points(n) for n in sorted(placed)]
    lo, hi = ranges[0].start, ranges[-1].stop
    if [r.start for r in ranges[1:]] != [r.stop for r in ranges[:-1]] or hi != base.terrain.n_points:
        raise RuntimeError("Catcher-v0's placed objects are not the last merged points")  # pragma: no cover
    (dx_lo, dx_hi), (dy_lo, dy_hi) = CATCHER_DX_RANGE, CATCHER_DY_RANGE
    keys = tuple((dx, dy) for dx in range(dx_lo, dx_hi + 1) for dy in range(dy_lo, dy_hi + 1))
    blocks = []
    for key in keys:
        objects = sorted((placed_spec(o) for o in catcher_objects(key)), key=lambda o: o.name)
        blocks.append(np.concatenate([build_voxel_object(o.grid, o.origin, o.connections).positions
                                      for o in objects]))
    return replace(base, placements=np.stack(blocks), placed_points=(lo, hi), placement_keys=keys,
                   default_placement=keys.index(tuple(CATCHER_DEFAULT_OFFSETS)))


WORLD_NAMES = tuple(PAPER_WORLDS)  # the paper's short names
