"""Worlds as data: named voxel objects on a cell grid, and EvoGym's world-file format (spec section 7).

A `WorldSpec` is what EvoGym's `EvoWorld` holds: named objects, each a material matrix (row 0
= top), the world cell of its bounding box's bottom-left cell, and an optional connection
list. `load_world_file` reads EvoGym's JSON files; the 33 files of EvoGym 2.0.0 ship as
package data and load with `packaged_world`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .voxel_object import ACT_H, ACT_V, EMPTY, FIXED, VoxelObject, build_voxel_object, full_connections, neighbour_links

WORLD_FILE_NAMES = tuple(sorted(
    entry.name[:-len(".json")] for entry in resources.files(__package__).joinpath("world_files").iterdir()
    if entry.name.endswith(".json")
))  # the stems of the shipped world_files/*.json: EvoGym 2.0.0's envs/sim_files/*.json (and any task added here)


MAX_OBJECT_CELLS = 1_000_000  # an object's bounding box, W * H cells: its matrix is allocated whole


class WorldFileError(ValueError):
    """A world file that cannot be read; the message names the file and the field."""


@dataclass(frozen=True, eq=False)
class WorldObjectSpec:
    """One named object of a world, as EvoGym's `WorldObject` describes it (spec 1, 7).

    `grid` holds material codes 0..5 with row 0 the TOP row; `origin` is the world cell
    (x, y) of the bounding box's bottom-left cell, y counted from the bottom; `connections`
    is a (2, k) array of connected local-index pairs (indices into `grid.flatten()`), None
    meaning full 4-connectivity. Checked on creation; arrays are stored read-only.
    """

    name: str
    grid: np.ndarray
    origin: tuple[int, int]
    connections: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"object name must be a non-empty string, got {self.name!r}")
        grid = np.array(self.grid)
        if grid.ndim != 2 or grid.size == 0 or grid.dtype.kind not in "iu":
            raise ValueError(f"object {self.name!r}: grid must be a non-empty 2-D integer matrix, "
                             f"got shape {grid.shape} dtype {grid.dtype}")
        grid = grid.astype(np.int64)
        x, y = self.origin
        if not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (x, y)) or x < 0 or y < 0:
            raise ValueError(f"object {self.name!r}: origin must be two non-negative integers, got {self.origin!r}")
        connections = None
        if self.connections is not None:
            connections = np.array(self.connections)
        try:
            neighbour_links(grid, connections)
        except ValueError as err:
            raise ValueError(f"object {self.name!r}: {err}") from None
        if connections is not None:
            connections = connections.astype(np.int64)
            connections.setflags(write=False)
        grid.setflags(write=False)
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "origin", (int(x), int(y)))
        object.__setattr__(self, "connections", connections)

    @property
    def is_robot(self) -> bool:
        """EvoGym's rule: an object with any actuator cell is a robot (spec 1.3)."""
        return bool(np.isin(self.grid, (ACT_H, ACT_V)).any())

    def cells(self) -> dict[tuple[int, int], int]:
        """World cell (x, y) -> material of every non-empty cell."""
        H = self.grid.shape[0]
        ox, oy = self.origin
        rows, cols = np.nonzero(self.grid != EMPTY)
        return {(ox + int(c), oy + H - 1 - int(r)): int(self.grid[r, c]) for r, c in zip(rows, cols)}

    def build(self) -> VoxelObject:
        """The object's points, springs and cells, in EvoGym's creation order (spec 1)."""
        return build_voxel_object(self.grid, self.origin, self.connections)


@dataclass
class WorldSpec:
    """A named world: objects in insertion order, plus the grid size a file declares.

    EvoGym grows the grid to fit every object and the size has no physical effect (spec 7);
    `extent` gives the grown size. Objects are checked as they are added: names are unique
    and no two objects occupy the same cell. EvoGym's `EvoWorld.add_object` is stricter and
    order-dependent: it also refuses a new object whose bounding box covers a cell that is
    already occupied, even where the new object's own cell there is empty.
    """

    name: str
    objects: tuple[WorldObjectSpec, ...] = ()
    grid_size: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        given, self.objects = tuple(self.objects), ()
        for spec in given:
            self.add_object(spec)

    def add_object(self, spec: WorldObjectSpec) -> None:
        """Append an object; refuse a duplicate name or a cell another object already holds."""
        if not isinstance(spec, WorldObjectSpec):
            raise TypeError(f"expected a WorldObjectSpec, got {type(spec).__name__}")
        if spec.name in self.names:
            raise ValueError(f"world {self.name!r} already has an object named {spec.name!r}")
        new_cells = spec.cells()
        for other in self.objects:
            shared = new_cells.keys() & other.cells().keys()
            if shared:
                x, y = min(shared)
                raise ValueError(f"world {self.name!r}: object {spec.name!r} overlaps object {other.name!r} "
                                 f"at cell (x={x}, y={y}) ({len(shared)} shared cell(s))")
        self.objects = self.objects + (spec,)

    def add_from_array(self, name: str, structure: np.ndarray, x: int, y: int,
                       connections: np.ndarray | None = None) -> WorldObjectSpec:
        """Add an object from a matrix (row 0 = top) whose bottom-left cell sits at world (x, y).

        The same call as EvoGym's `EvoWorld.add_from_array`; returns the added object.
        """
        spec = WorldObjectSpec(name, np.asarray(structure), (x, y), connections)
        self.add_object(spec)
        return spec

    def object(self, name: str) -> WorldObjectSpec:
        for spec in self.objects:
            if spec.name == name:
                return spec
        raise KeyError(f"world {self.name!r} has no object {name!r}; it has {list(self.names)}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self.objects)

    def simulation_order(self) -> tuple[WorldObjectSpec, ...]:
        """Objects in the order EvoGym creates them: robots first, then by name (spec 1.3).

        Names compare as strings, so "block_10" comes before "block_2".
        """
        return tuple(sorted(self.objects, key=lambda spec: (not spec.is_robot, spec.name)))

    @property
    def extent(self) -> tuple[int, int]:
        """(width, height) in cells: the declared grid grown to hold every object."""
        width, height = self.grid_size
        for spec in self.objects:
            H, W = spec.grid.shape
            width, height = max(width, spec.origin[0] + W), max(height, spec.origin[1] + H)
        return width, height


# ---------------------------------------------------------------------------------------------
# EvoGym's JSON world files
# ---------------------------------------------------------------------------------------------

def load_world_file(path: str | Path) -> WorldSpec:
    """Read an EvoGym world file (spec 7); the world is named after the file's stem.

    Raises WorldFileError naming the file and the field for anything malformed.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise WorldFileError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    return parse_world(text, source=str(path), name=path.stem)


def packaged_world(name: str) -> WorldSpec:
    """One of the world files shipped with the package (`WORLD_FILE_NAMES`: EvoGym 2.0.0's 33)."""
    stem = name[:-5] if name.endswith(".json") else name
    if stem not in WORLD_FILE_NAMES:
        raise ValueError(f"unknown world file {name!r}; packaged worlds: {', '.join(WORLD_FILE_NAMES)}")
    text = resources.files(__package__).joinpath("world_files", f"{stem}.json").read_text()
    return parse_world(text, source=f"{stem}.json", name=stem)


def parse_world(text: str, source: str, name: str) -> WorldSpec:
    """Parse world-file text; `source` names the file in error messages."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise WorldFileError(f"{source}: not valid JSON ({err})") from None
    except RecursionError:
        raise WorldFileError(f"{source}: not a world file (JSON nested too deeply)") from None
    except ValueError as err:  # e.g. an integer of more digits than Python converts
        raise WorldFileError(f"{source}: not valid JSON ({str(err).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise WorldFileError(f"{source}: top level must be a JSON object, got {type(data).__name__}")
    width = _positive_int(data, "grid_width", source)
    height = _positive_int(data, "grid_height", source)
    objects = _field(data, "objects", dict, source, "objects")
    world = WorldSpec(name, grid_size=(width, height))
    for obj_name, obj in objects.items():
        spec = _parse_object(obj_name, obj, width, height, source)
        try:
            world.add_object(spec)
        except ValueError as err:
            raise WorldFileError(f"{source}: objects.{obj_name}: {err}") from None
    return world


def _field(data: dict, key: str, kind: type, source: str, where: str):
    if key not in data:
        raise WorldFileError(f"{source}: {where}: missing")
    value = data[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise WorldFileError(f"{source}: {where}: expected {kind.__name__}, got {type(value).__name__}")
    return value


def _positive_int(data: dict, key: str, source: str) -> int:
    value = _field(data, key, int, source, key)
    if value < 1:
        raise WorldFileError(f"{source}: {key}: must be at least 1, got {value}")
    return value


def _int_list(data: dict, key: str, source: str, where: str) -> list[int]:
    values = _field(data, key, list, source, where)
    for k, v in enumerate(values):
        if not isinstance(v, int) or isinstance(v, bool):
            raise WorldFileError(f"{source}: {where}[{k}]: expected int, got {v!r}")
    return values


def _parse_object(obj_name: str, obj, width: int, height: int, source: str) -> WorldObjectSpec:
    """One file object -> bounding-box grid (top row first), origin and connections."""
    where = f"objects.{obj_name}"
    if not isinstance(obj, dict):
        raise WorldFileError(f"{source}: {where}: expected object, got {type(obj).__name__}")
    indices = _int_list(obj, "indices", source, f"{where}.indices")
    types = _int_list(obj, "types", source, f"{where}.types")
    neighbors = _field(obj, "neighbors", dict, source, f"{where}.neighbors")
    if not indices:
        raise WorldFileError(f"{source}: {where}.indices: object has no cells")
    if len(types) != len(indices):
        raise WorldFileError(f"{source}: {where}.types: length {len(types)} != indices length {len(indices)}")
    seen: set[int] = set()
    for k, (index, code) in enumerate(zip(indices, types)):
        if not 0 <= index < width * height:
            raise WorldFileError(f"{source}: {where}.indices[{k}]: index {index} is outside the "
                                 f"{width}x{height} grid (0..{width * height - 1})")
        if index in seen:
            raise WorldFileError(f"{source}: {where}.indices[{k}]: index {index} listed twice")
        seen.add(index)
        if not EMPTY < code <= FIXED:
            raise WorldFileError(f"{source}: {where}.types[{k}]: material {code} outside 1..{FIXED} "
                                 "(0 is empty: leave the index out)")
    keys = {str(i) for i in indices}
    if neighbors.keys() != keys:
        missing, extra = sorted(keys - neighbors.keys(), key=int), sorted(neighbors.keys() - keys)
        detail = f"no entry for cell(s) {missing[:5]}" if missing else f"entries for cell(s) {extra[:5]} not in indices"
        raise WorldFileError(f"{source}: {where}.neighbors: {detail}")

    xs, ys = [i % width for i in indices], [i // width for i in indices]
    x0, y0 = min(xs), min(ys)
    W, H = max(xs) - x0 + 1, max(ys) - y0 + 1
    if W * H > MAX_OBJECT_CELLS:
        raise WorldFileError(f"{source}: {where}.indices: the object's bounding box is {W}x{H} cells, more than "
                             f"{MAX_OBJECT_CELLS} (EvoGym's largest object spans 750)")

    def local(index: int) -> int:
        return (H - 1 - (index // width - y0)) * W + (index % width - x0)

    grid = np.zeros((H, W), dtype=np.int64)
    for index, code in zip(indices, types):
        grid.flat[local(index)] = code
    pairs: set[tuple[int, int]] = set()
    for index in indices:
        listed = neighbors[str(index)]
        if not isinstance(listed, list):
            raise WorldFileError(f"{source}: {where}.neighbors.{index}: expected list, got {type(listed).__name__}")
        for other in listed:
            if not isinstance(other, int) or isinstance(other, bool) or other not in seen:
                raise WorldFileError(f"{source}: {where}.neighbors.{index}: {other!r} is not a cell of this object")
            dx, dy = other % width - index % width, other // width - index // width
            if abs(dx) + abs(dy) != 1:
                raise WorldFileError(f"{source}: {where}.neighbors.{index}: cell {other} is not side by side with {index}")
            a, b = local(index), local(other)
            pairs.add((min(a, b), max(a, b)))
    # A pair listed in one direction only still connects both cells, as in EvoGym.
    connections = np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2).T
    full = full_connections(grid)
    if connections.shape == full.shape and np.array_equal(connections, full[:, np.lexsort(full[::-1])]):
        connections = None
    try:
        return WorldObjectSpec(obj_name, grid, (x0, y0), connections)
    except ValueError as err:
        raise WorldFileError(f"{source}: {where}: {err}") from None
