"""Host-side construction of a voxel object's static topology (EvoGym's builder rules).

Everything the kernels need about one object -- corner points, springs, cells, surface
sides, fixed points, actuated sides -- is derived here once, in numpy, from the material
matrix and the placement. The order of points and edges follows EvoGym (spec section 1) so
that initial positions are bit-identical and summation orders stay close.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VOXEL = 0.1

EMPTY, RIGID, SOFT, ACT_H, ACT_V, FIXED = 0, 1, 2, 3, 4, 5

# corner slots in the cell record: TL, TR, BR, BL
TL, TR, BR, BL = 0, 1, 2, 3
# side slots in the cell record: top, right, bottom, left
TOP, RIGHT, BOTTOM, LEFT = 0, 1, 2, 3

STIFF_SIDE = {RIGID: 3e8 / 3.5, FIXED: 3e8 / 3.5, SOFT: 3e8 / 6, ACT_H: 3e8 / 5, ACT_V: 3e8 / 5}
STIFF_DIAG = {RIGID: 3e8 / 7, FIXED: 3e8 / 7, SOFT: 3e8 / 24, ACT_H: 3e8 / 10, ACT_V: 3e8 / 10}
SIDE_REST = 0.1
DIAG_REST = float(np.sqrt(0.02))


@dataclass(frozen=True)
class VoxelObject:
    """Static topology and initial state of one object (a robot or a terrain piece)."""

    grid: np.ndarray  # (H, W) material codes, row 0 = top
    origin: tuple[int, int]  # world cell (x, y) of the bounding box's bottom-left cell
    positions: np.ndarray  # (n_points, 2) float64 initial corner positions
    fixed: np.ndarray  # (n_points,) bool
    edges: np.ndarray  # (n_edges, 2) int point indices
    rest_length: np.ndarray  # (n_edges,) L0
    stiffness: np.ndarray  # (n_edges,) k
    cell_type: np.ndarray  # (n_cells,) material code
    cell_rc: np.ndarray  # (n_cells, 2) (row, col) in the object's grid
    cell_corners: np.ndarray  # (n_cells, 4) point indices TL, TR, BR, BL
    cell_sides: np.ndarray  # (n_cells, 4) edge indices top, right, bottom, left
    side_surface: np.ndarray  # (n_cells, 4) bool: side has no connected neighbour
    side_ends: np.ndarray  # (n_cells, 4, 2) point indices in stored (outward-normal) order
    actuator_cells: np.ndarray  # (n_act,) cell indices of actuators in scan order
    actuator_edges: np.ndarray  # (n_act, 2) the two sides each actuator drives

    @property
    def n_points(self) -> int:
        return len(self.positions)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @property
    def n_cells(self) -> int:
        return len(self.cell_type)

    @property
    def surface_cells(self) -> np.ndarray:
        return np.flatnonzero(self.side_surface.any(axis=1))

    @property
    def rigid_cells(self) -> np.ndarray:
        return np.flatnonzero(self.cell_type == RIGID)


def build_voxel_object(grid: np.ndarray, origin: tuple[int, int]) -> VoxelObject:
    """Build an object with full 4-connectivity, following EvoGym's creation order.

    The grid must be non-empty and 4-connected (checked by callers that face users).
    """
    grid = np.asarray(grid, dtype=np.int64)
    H, W = grid.shape
    ox, oy = origin
    filled = grid != EMPTY

    def has(r: int, c: int) -> bool:
        return 0 <= r < H and 0 <= c < W and bool(filled[r, c])

    cell_of = -np.ones((H, W), dtype=np.int64)
    corners: list[list[int]] = []
    positions: list[tuple[float, float]] = []

    def new_point(r_line: int, c_line: int) -> int:
        x = ox * VOXEL + c_line * VOXEL
        y = (oy * VOXEL + H * VOXEL) - r_line * VOXEL
        positions.append((x, y))
        return len(positions) - 1

    edges: list[tuple[int, int]] = []
    rest: list[float] = []
    sides: list[list[int]] = []
    types: list[int] = []
    rcs: list[tuple[int, int]] = []

    def new_edge(a: int, b: int, length: float) -> int:
        edges.append((a, b))
        rest.append(length)
        return len(edges) - 1

    for r in range(H):
        for c in range(W):
            if not filled[r, c]:
                continue
            top, left = has(r - 1, c), has(r, c - 1)
            right = has(r, c + 1)
            tl_diag = (top and has(r - 1, c - 1)) or (left and has(r - 1, c - 1))
            tr_diag = (top and has(r - 1, c + 1)) or (right and has(r - 1, c + 1))
            up = cell_of[r - 1, c] if top else -1
            lf = cell_of[r, c - 1] if left else -1

            tl = -1
            if top:
                tl = corners[up][BL]
            if left:
                tl = corners[lf][TR]
            if tl_diag:
                tl = corners[cell_of[r - 1, c - 1]][BR]
            if tl < 0:
                tl = new_point(r, c)
            tr = -1
            if top:
                tr = corners[up][BR]
            if tr_diag:
                tr = corners[cell_of[r - 1, c + 1]][BL]
            if tr < 0:
                tr = new_point(r, c + 1)
            bl = corners[lf][BR] if left else new_point(r + 1, c)
            br = new_point(r + 1, c + 1)

            idx = len(corners)
            cell_of[r, c] = idx
            corners.append([tl, tr, br, bl])
            types.append(int(grid[r, c]))
            rcs.append((r, c))

            e_top = sides[up][BOTTOM] if top else new_edge(tl, tr, SIDE_REST)
            e_bottom = new_edge(bl, br, SIDE_REST)
            e_left = sides[lf][RIGHT] if left else new_edge(tl, bl, SIDE_REST)
            e_right = new_edge(tr, br, SIDE_REST)
            sides.append([e_top, e_right, e_bottom, e_left])

    n_sides = len(edges)
    stiffness = [STIFF_SIDE[RIGID]] * n_sides
    for ci, t in enumerate(types):
        tl, tr, br, bl = corners[ci]
        new_edge(tr, bl, DIAG_REST)
        new_edge(tl, br, DIAG_REST)
        stiffness += [STIFF_DIAG[t], STIFF_DIAG[t]]
        if t in (SOFT, ACT_H, ACT_V):
            for e in sides[ci]:
                stiffness[e] = STIFF_SIDE[t]

    n_cells = len(types)
    cell_corners = np.array(corners, dtype=np.int64).reshape(n_cells, 4)
    cell_rc = np.array(rcs, dtype=np.int64).reshape(n_cells, 2)
    side_surface = np.zeros((n_cells, 4), dtype=bool)
    side_ends = np.zeros((n_cells, 4, 2), dtype=np.int64)
    for ci, (r, c) in enumerate(rcs):
        tl, tr, br, bl = corners[ci]
        side_surface[ci] = [not has(r - 1, c), not has(r, c + 1), not has(r + 1, c), not has(r, c - 1)]
        side_ends[ci] = [(tl, tr), (tr, br), (br, bl), (bl, tl)]

    fixed = np.zeros(len(positions), dtype=bool)
    for ci, t in enumerate(types):
        if t == FIXED:
            fixed[corners[ci]] = True

    act = [ci for ci, t in enumerate(types) if t in (ACT_H, ACT_V)]
    act_edges = [
        (sides[ci][TOP], sides[ci][BOTTOM]) if types[ci] == ACT_H else (sides[ci][LEFT], sides[ci][RIGHT])
        for ci in act
    ]

    return VoxelObject(
        grid=grid,
        origin=(int(ox), int(oy)),
        positions=np.array(positions, dtype=np.float64).reshape(-1, 2),
        fixed=fixed,
        edges=np.array(edges, dtype=np.int64).reshape(-1, 2),
        rest_length=np.array(rest, dtype=np.float64),
        stiffness=np.array(stiffness, dtype=np.float64),
        cell_type=np.array(types, dtype=np.int64),
        cell_rc=cell_rc,
        cell_corners=cell_corners,
        cell_sides=np.array(sides, dtype=np.int64).reshape(n_cells, 4),
        side_surface=side_surface,
        side_ends=side_ends,
        actuator_cells=np.array(act, dtype=np.int64),
        actuator_edges=np.array(act_edges, dtype=np.int64).reshape(-1, 2),
    )
