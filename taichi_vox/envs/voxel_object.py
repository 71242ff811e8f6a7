"""Host-side construction of a voxel object's static topology (EvoGym's builder rules).

Everything the kernels need about one object -- corner points, springs, cells, surface
sides, fixed points, actuated sides -- is derived here once, in numpy, from the material
matrix, the connection list and the placement. The order of points and edges follows EvoGym
(spec section 1) so that initial positions are bit-identical and summation orders stay close.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import VOXEL_SIZE

VOXEL = VOXEL_SIZE  # simulation units per voxel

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


def full_connections(grid: np.ndarray) -> np.ndarray:
    """Every pair of 4-adjacent non-empty cells, as a (2, k) array of local indices.

    Local index = row * W + col on the top-down matrix (spec section 0), the same format
    EvoGym's `get_full_connectivity` returns; pairs are listed once, lower index first.
    """
    filled = np.asarray(grid) != EMPTY
    H, W = filled.shape
    pairs = []
    for r in range(H):
        for c in range(W):
            if not filled[r, c]:
                continue
            if c + 1 < W and filled[r, c + 1]:
                pairs.append((r * W + c, r * W + c + 1))
            if r + 1 < H and filled[r + 1, c]:
                pairs.append((r * W + c, (r + 1) * W + c))
    return np.array(pairs, dtype=np.int64).reshape(-1, 2).T


def _full_links(filled: np.ndarray) -> np.ndarray:
    """Neighbour flags (H*W, 4: top, right, bottom, left) of full 4-connectivity."""
    H, W = filled.shape
    links = np.zeros((H, W, 4), dtype=bool)
    links[1:, :, TOP] = filled[1:] & filled[:-1]
    links[:-1, :, BOTTOM] = filled[:-1] & filled[1:]
    links[:, 1:, LEFT] = filled[:, 1:] & filled[:, :-1]
    links[:, :-1, RIGHT] = filled[:, :-1] & filled[:, 1:]
    return links.reshape(H * W, 4)


def _links_from_connections(filled: np.ndarray, connections) -> np.ndarray:
    """Neighbour flags from a user connection list, after checking every pair (spec 1.1).

    EvoGym orders each pair i < j, then j - i = 1 (W != 1) sets RIGHT on i and LEFT on j
    with no same-row check, and j - i = W sets BOTTOM on i and TOP on j; any other pair is
    silently ignored. Its Python layer refuses only pairs naming empty or missing cells.
    Here every pair must name two side-by-side non-empty cells: a pair across a row break
    (last cell of one row, first of the next) would be glued by EvoGym into a distorted
    body, and a diagonal or distant pair would be dropped without a word, so both are
    refused. Duplicates and either order are accepted (the flags are the same).
    """
    H, W = filled.shape
    try:
        arr = np.asarray(connections)
    except (ValueError, TypeError):  # ragged nested lists
        raise ValueError("connections must be a (2, k) array of local cell indices (its rows differ in length)") from None
    if arr.ndim != 2 or arr.shape[0] != 2:
        raise ValueError(f"connections must be a (2, k) array of local cell indices, got shape {arr.shape}")
    if arr.size and arr.dtype.kind not in "iu":
        if arr.dtype.kind != "f" or not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise ValueError(f"connections must hold integer cell indices, got dtype {arr.dtype}")
    outside = ((arr < 0) | (arr >= H * W)).any(axis=0) if arr.size else np.zeros(0, dtype=bool)
    if outside.any():  # checked before the cast, so a huge index is reported as itself
        a, b = (v.item() for v in arr[:, np.flatnonzero(outside)[0]])
        idx = a if not 0 <= a < H * W else b
        raise ValueError(f"connection ({a}, {b}): index {idx} is outside the {H}x{W} grid (0..{H * W - 1})")
    pairs = arr.astype(np.int64).T
    flat = filled.reshape(-1)
    links = np.zeros((H * W, 4), dtype=bool)
    for a, b in pairs:
        for idx in (a, b):
            if not 0 <= idx < H * W:
                raise ValueError(f"connection ({a}, {b}): index {idx} is outside the {H}x{W} grid (0..{H * W - 1})")
            if not flat[idx]:
                raise ValueError(f"connection ({a}, {b}): cell {idx} (row {idx // W}, col {idx % W}) is empty")
        i, j = min(a, b), max(a, b)
        if j - i == 1 and W != 1 and i // W == j // W:
            links[i, RIGHT] = links[j, LEFT] = True
        elif j - i == W:
            links[i, BOTTOM] = links[j, TOP] = True
        else:
            raise ValueError(
                f"connection ({a}, {b}): cells (row {a // W}, col {a % W}) and (row {b // W}, col {b % W}) "
                "are not side by side; only 4-adjacent cells can be connected"
            )
    return links


def _is_linked_whole(flat: np.ndarray, links: np.ndarray, W: int) -> bool:
    """True when the non-empty cells form one component through the neighbour flags (spec 1.8)."""
    cells = np.flatnonzero(flat)
    seen = {int(cells[0])}
    stack = [int(cells[0])]
    steps = ((TOP, -W), (RIGHT, 1), (BOTTOM, W), (LEFT, -1))
    while stack:
        i = stack.pop()
        for slot, step in steps:
            if links[i, slot] and i + step not in seen:
                seen.add(i + step)
                stack.append(i + step)
    return len(seen) == len(cells)


def _check_grid(grid: np.ndarray) -> None:
    if grid.ndim != 2 or grid.size == 0:
        raise ValueError(f"grid must be a non-empty 2-D matrix, got shape {grid.shape}")
    if grid.min() < EMPTY or grid.max() > FIXED:
        bad = sorted(set(grid[(grid < EMPTY) | (grid > FIXED)].tolist()))
        raise ValueError(f"grid has material codes {bad} outside {EMPTY}..{FIXED}")
    if not (grid != EMPTY).any():
        raise ValueError("grid has no non-empty cell")


def neighbour_links(grid: np.ndarray, connections: np.ndarray | None = None) -> np.ndarray:
    """Checked neighbour flags of every grid cell: (H*W, 4) bool, slots top, right, bottom, left.

    Raises ValueError for a malformed grid or connection list, or for a body that is not one
    component through its connections (EvoGym refuses to build those, spec 1.8).
    """
    grid = np.asarray(grid, dtype=np.int64)
    _check_grid(grid)
    H, W = grid.shape
    filled = grid != EMPTY
    if connections is None:
        links = _full_links(filled)
    else:
        links = _links_from_connections(filled, connections)
    if not _is_linked_whole(filled.reshape(-1), links, W):
        what = "4-connected" if connections is None else "connected through its connection list"
        raise ValueError(f"the {H}x{W} grid is not {what} (EvoGym builds only single-component objects)")
    return links


def build_voxel_object(
    grid: np.ndarray, origin: tuple[int, int], connections: np.ndarray | None = None
) -> VoxelObject:
    """Build an object following EvoGym's creation order (spec section 1).

    `connections` is EvoGym's (2, k) list of connected pairs of local indices into
    `grid.flatten()` (row-major, row 0 = top); None means full 4-connectivity, which is what
    every robot and every packaged world uses. Corners and sides are shared only between
    connected cells, so a pair left out splits the body there: coincident but separate
    points, no spring across, and surface sides on both faces (spec 1.2, 1.4, 1.9).
    Raises ValueError as `neighbour_links` does.
    """
    grid = np.asarray(grid, dtype=np.int64)
    return _build(grid, origin, neighbour_links(grid, connections))


def _diagonal_links(links: np.ndarray, i: int, W: int) -> tuple[bool, bool]:
    """Whether cell i shares its TL / TR corner with the diagonal cell (spec 1.1).

    A diagonal is reached through a connected path of two sides: up then sideways, or
    sideways then up. Only these derived flags let corners be shared across a diagonal.
    """
    top_left = (links[i, TOP] and links[i - W, LEFT]) or (links[i, LEFT] and links[i - 1, TOP])
    top_right = (links[i, TOP] and links[i - W, RIGHT]) or (links[i, RIGHT] and links[i + 1, TOP])
    return bool(top_left), bool(top_right)


def _build(grid: np.ndarray, origin: tuple[int, int], links: np.ndarray) -> VoxelObject:
    """Scan the cells top row first, left to right, creating or sharing corners and sides.

    Neighbours are found by local-index offsets (i - W above, i - 1 to the left), as EvoGym
    does; candidates for a corner are tried in EvoGym's order and the last existing one wins
    (spec 1.2). Cells right of or below the current one are not built yet, so they never
    offer a corner, and the bottom and right sides are always new (spec 1.4).
    """
    H, W = grid.shape
    ox, oy = origin
    cell_of = -np.ones(H * W, dtype=np.int64)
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
            i = r * W + c
            if grid[r, c] == EMPTY:
                continue
            top, left = bool(links[i, TOP]), bool(links[i, LEFT])
            tl_diag, tr_diag = _diagonal_links(links, i, W)
            up = cell_of[i - W] if top else -1
            lf = cell_of[i - 1] if left else -1

            tl = -1
            if top:
                tl = corners[up][BL]
            if left:
                tl = corners[lf][TR]
            if tl_diag:
                tl = corners[cell_of[i - W - 1]][BR]
            if tl < 0:
                tl = new_point(r, c)
            tr = -1
            if top:
                tr = corners[up][BR]
            if tr_diag:
                tr = corners[cell_of[i - W + 1]][BL]
            if tr < 0:
                tr = new_point(r, c + 1)
            bl = corners[lf][BR] if left else new_point(r + 1, c)
            br = new_point(r + 1, c + 1)

            cell_of[i] = len(corners)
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
    # spec 1.9: a side is a surface side when no connected neighbour lies across it
    side_surface = ~links[cell_rc[:, 0] * W + cell_rc[:, 1]]
    side_ends = np.zeros((n_cells, 4, 2), dtype=np.int64)
    for ci in range(n_cells):
        tl, tr, br, bl = corners[ci]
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


def connected_components(n: int, pairs: np.ndarray) -> np.ndarray:
    """Connected-component label of each of n items joined by `pairs` (labels in order of each
    component's first item: a root is always its component's smallest index)."""
    parent = np.arange(n)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in pairs:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([find(i) for i in range(n)])
    _, label = np.unique(roots, return_inverse=True)
    return label
