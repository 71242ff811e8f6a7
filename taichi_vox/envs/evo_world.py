"""EvoGym's world-building API under its own names: `EvoWorld`, `WorldObject`, `Pair`.

Code written for ``evogym.EvoWorld`` runs unchanged: the same methods, the same attributes
(``world.grid`` with row 0 at the bottom, ``world.grid_size.x``, ``world.objects[name]``,
``obj.pos``, ``obj.neighbors``), the same growth of the grid and the same refusals, with
EvoGym's messages (an object is refused when any cell of its bounding box is taken:
`envs.placement`). What differs: a world file is read by taichi_vox's strict reader
(`world_file.parse_world`), so a malformed file is one line naming the file and the field
instead of a KeyError; `add_from_array` checks the body as `WorldObjectSpec` does (material
codes, connections) before placing it. `to_specs` hands the objects to the simulator
(`taichi_vox.EvoSim`), which lives in a higher layer.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .placement import OVERLAP, check_box_free
from .voxel_object import ACT_H, ACT_V, EMPTY, full_connections
from .world_file import WorldFileError, WorldObjectSpec, parse_world


@dataclass
class Pair:
    """EvoGym's (x, y) pair; hashable by value (it keys `WorldObject.neighbors`)."""

    x: int
    y: int

    def __hash__(self) -> int:
        return hash((self.x, self.y))

    def __eq__(self, other) -> bool:
        return isinstance(other, Pair) and (self.x, self.y) == (other.x, other.y)


class WorldObject:
    """One named object: ``grid`` (row 0 = bottom, as EvoGym stores it), ``pos`` (its
    bottom-left cell), ``grid_size`` and ``neighbors`` (connected cells, as Pairs)."""

    def __init__(self) -> None:
        self.name = ""
        self.pos = Pair(0, 0)
        self.grid_size = Pair(0, 0)
        self.voxels: list[Pair] = []
        self.grid: np.ndarray = np.zeros((0, 0), dtype=np.int64)
        self.neighbors: dict[Pair, list[Pair]] = {}

    # --- loading ---------------------------------------------------------------------------
    @classmethod
    def from_array(cls, name: str, structure: np.ndarray, connections: np.ndarray | None = None) -> "WorldObject":
        """An object from a material matrix (row 0 = top) and EvoGym's (2, k) connections
        (indices into ``structure.flatten()``; None: every side-by-side pair)."""
        out = cls()
        out.load_from_array(name, structure, connections)
        return out

    def load_from_array(self, name: str, structure: np.ndarray, connections: np.ndarray | None = None) -> None:
        spec = WorldObjectSpec(name, _integer_grid(name, structure), (0, 0), connections)  # checks it
        self._load_spec(spec)

    @classmethod
    def from_json(cls, file_path: str) -> "WorldObject":
        """The one object of a world file (ValueError if it holds more than one)."""
        world = EvoWorld.from_json(file_path)
        if len(world.objects) != 1:
            raise ValueError(f"loaded file, {file_path}, contains more than one object")
        return next(iter(world.objects.values()))

    def load_from_json(self, file_path: str) -> None:
        other = WorldObject.from_json(file_path)
        self.__dict__.update(other.copy().__dict__)

    def _load_spec(self, spec: WorldObjectSpec) -> None:
        structure = spec.grid
        H, W = structure.shape
        self.name = spec.name
        self.grid = np.flipud(structure).copy()
        self.grid_size = Pair(W, H)
        self.pos = Pair(*spec.origin)
        self.voxels = [Pair(x, y) for y in range(H) for x in range(W) if self.grid[y, x] != EMPTY]
        pairs = full_connections(structure) if spec.connections is None else spec.connections
        self.neighbors = {}
        for a, b in np.asarray(pairs).T.tolist():
            pa = Pair(a % W, H - 1 - a // W)
            pb = Pair(b % W, H - 1 - b // W)
            self.neighbors.setdefault(pa, []).append(pb)
            self.neighbors.setdefault(pb, []).append(pa)

    # --- placing -----------------------------------------------------------------------------
    def set_pos(self, x: int, y: int) -> None:
        self.pos = Pair(int(x), int(y))

    def translate(self, dx: int, dy: int) -> None:
        self.pos = Pair(self.pos.x + int(dx), self.pos.y + int(dy))

    def copy(self) -> "WorldObject":
        out = WorldObject()
        out.name, out.pos, out.grid_size = self.name, Pair(self.pos.x, self.pos.y), Pair(*astuple(self.grid_size))
        out.voxels, out.grid = list(self.voxels), self.grid.copy()
        out.neighbors = {k: list(v) for k, v in self.neighbors.items()}
        return out

    @property
    def is_robot(self) -> bool:
        """EvoGym's rule: an object with an actuator cell is a robot."""
        return bool(np.isin(self.grid, (ACT_H, ACT_V)).any())

    def structure(self) -> np.ndarray:
        """The material matrix with row 0 at the top (what `add_from_array` takes)."""
        return np.flipud(self.grid).copy()

    def connections(self) -> np.ndarray:
        """EvoGym's (2, k) connections, each pair once, as indices into ``structure().flatten()``."""
        W, H = self.grid_size.x, self.grid_size.y
        pairs = {tuple(sorted(((H - 1 - a.y) * W + a.x, (H - 1 - b.y) * W + b.x)))
                 for a, others in self.neighbors.items() for b in others}
        return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2).T

    def to_spec(self) -> WorldObjectSpec:
        """This object as the simulator's world description takes it."""
        return WorldObjectSpec(self.name, self.structure(), (self.pos.x, self.pos.y), self.connections())


def astuple(pair: Pair) -> tuple[int, int]:
    return pair.x, pair.y


def _integer_grid(name: str, structure) -> np.ndarray:
    """A body matrix as integers (EvoGym's `sample_robot` gives floats); one line naming the object otherwise."""
    arr = np.asarray(structure)
    if arr.dtype.kind == "f":
        if not (np.isfinite(arr).all() and (arr == np.round(arr)).all()):
            raise ValueError(f"object {name!r}: structure must hold integer material codes 0..5")
        arr = arr.astype(np.int64)
    return arr


class EvoWorld:
    """The layout of a world: named objects on a grid that grows to hold them (EvoGym's class)."""

    def __init__(self) -> None:
        self.grid = np.array([[0]])
        self.grid_size = Pair(1, 1)
        self.objects: dict[str, WorldObject] = {}

    @classmethod
    def from_json(cls, file_path: str) -> "EvoWorld":
        """A world from an EvoGym world file (WorldFileError, one line naming the file and the
        field, for a malformed one)."""
        out = cls()
        out.add_from_json(file_path)
        return out

    def add_from_json(self, file_path: str) -> None:
        """Add every object of an EvoGym world file, in the file's order."""
        path = Path(file_path)
        try:
            text = path.read_bytes().decode("utf-8")
        except OSError as err:
            raise WorldFileError(f"{path}: cannot read the world file ({err.strerror})") from None
        except UnicodeDecodeError as err:
            raise WorldFileError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
        spec = parse_world(text, source=str(path), name=path.stem)
        for obj in spec.objects:
            if obj.name in self.objects:
                raise ValueError(f"cannot read in file {file_path} with duplicate object name: {obj.name}")
            new = WorldObject()
            new._load_spec(obj)  # an object of the parsed file, at its place
            self.add_object(new)

    def add_from_array(self, name: str, structure: np.ndarray, x: int, y: int,
                       connections: np.ndarray | None = None) -> None:
        """Add an object whose bottom-left cell is world (x, y); refused, with EvoGym's
        message, where its bounding box holds a cell of another object."""
        obj = WorldObject.from_array(name, structure, connections)
        obj.set_pos(x, y)
        self.add_object(obj)

    def add_object(self, obj: WorldObject) -> None:
        if not isinstance(obj, WorldObject):
            raise TypeError(f"add_object takes a WorldObject, got {type(obj).__name__}")
        if obj.name in self.objects:
            raise ValueError(f"cannot add object with duplicate name: {obj.name}")
        if obj.pos.x < 0 or obj.pos.y < 0:
            raise ValueError(f"cannot add object {obj.name} at cell ({obj.pos.x}, {obj.pos.y}): cells start at 0")
        x0, y0, W, H = obj.pos.x, obj.pos.y, obj.grid_size.x, obj.grid_size.y
        self._grow(x0 + W, y0 + H)
        region = self.grid[y0:y0 + H, x0:x0 + W]
        if region.any():  # EvoGym's test; then name what is there
            occupied = {}
            for other in self.objects.values():
                for v in other.voxels:
                    occupied[(other.pos.x + v.x, other.pos.y + v.y)] = other.name
            check_box_free(occupied, obj.name, x0, y0, W, H)
        self.grid[y0:y0 + H, x0:x0 + W] = obj.grid
        self.objects[obj.name] = obj

    def _grow(self, width: int, height: int) -> None:
        W, H = max(self.grid_size.x, width), max(self.grid_size.y, height)
        if (W, H) != (self.grid_size.x, self.grid_size.y):
            grown = np.zeros((H, W), dtype=self.grid.dtype)
            grown[:self.grid_size.y, :self.grid_size.x] = self.grid
            self.grid, self.grid_size = grown, Pair(W, H)

    def _require(self, obj_name: str) -> WorldObject:
        if obj_name not in self.objects:
            raise ValueError(f"world does not contain object named {obj_name}")
        return self.objects[obj_name]

    def remove_object(self, obj_name: str) -> WorldObject:
        """Remove an object by name and return it."""
        obj = self._require(obj_name).copy()
        x0, y0 = obj.pos.x, obj.pos.y
        self.grid[y0:y0 + obj.grid_size.y, x0:x0 + obj.grid_size.x] = 0
        del self.objects[obj_name]
        return obj

    def _replace(self, obj_name: str, place, refusal: str) -> None:
        original = self._require(obj_name)
        obj = self.remove_object(obj_name)
        place(obj)
        try:
            self.add_object(obj)
        except ValueError:
            self.add_object(original)  # nothing half-done: the object stays where it was
            raise ValueError(refusal.format(name=obj.name)) from None

    def translate_object(self, obj_name: str, dx: int, dy: int) -> None:
        self._replace(obj_name, lambda o: o.translate(dx, dy),
                      "cannot translate object {name} in world since the translated object overlaps with an "
                      "existing object")

    def move_object(self, obj_name: str, x: int, y: int) -> None:
        """Move an object so that its bottom-left cell is (x, y)."""
        self._replace(obj_name, lambda o: o.set_pos(x, y),
                      "cannot move object {name} to desired location since it will overlap with an existing object")

    def pretty_print(self, voxels_per_line: int = 50) -> None:
        """Print the grid: (R)igid, (S)oft, (H)orizontal and (V)ertical actuators, (F)ixed, '.' empty."""
        print(self.pretty_text(voxels_per_line), end="")

    def pretty_text(self, voxels_per_line: int = 50) -> str:
        """What `pretty_print` prints, as EvoGym prints it (rows from the top, bands of columns)."""
        glyph = {0: ". ", 1: "R ", 2: "S ", 3: "H ", 4: "V ", 5: "F "}
        out = []
        for start in range(0, self.grid_size.x, voxels_per_line):
            cols = range(start, min(self.grid_size.x, start + voxels_per_line))
            for y in reversed(range(self.grid_size.y)):
                out.append(f"\n{y % 10} | " + "".join(glyph[int(self.grid[y][x])] for x in cols))
            out.append("\n   -" + "--" * len(cols))
            out.append("\n    " + "".join(f"{x % 10} " for x in cols) + "\n")
        return "".join(out)

    def to_specs(self) -> tuple[WorldObjectSpec, ...]:
        """Every object as the simulator's world description takes it, in insertion order."""
        return tuple(obj.to_spec() for obj in self.objects.values())


__all__ = ["EvoWorld", "WorldObject", "Pair", "OVERLAP"]
