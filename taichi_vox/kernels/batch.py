"""Packing of per-body topologies into padded, robot-index-outermost arrays for the kernels,
and of those tables into the kernel's pooled arrays (`pool_tables`, `static_keys`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..envs.voxel_object import RIGID, VoxelObject, connected_components
from ..envs.worlds import World
from .layout import CELL, WORLD_COUNT, group_table_offsets


@dataclass(frozen=True)
class RobotBatch:
    """Padded static topology of N robots (numpy, int32 / float64)."""

    count: np.ndarray  # (N, 8)
    edge: np.ndarray  # (N, ER, 4) a, b, driver0, driver1
    edgef: np.ndarray  # (N, ER, 2) L0, k
    cell: np.ndarray  # (N, CR, N_CELL_COLS)
    lists: np.ndarray  # (N, 2, CR) surface cells, rigid cells
    pos0: np.ndarray  # (N, PR, 2)
    n_actuators: np.ndarray  # (N,)
    ctrl: np.ndarray  # (N, A + Hmax*Wmax) actuator cells, then cell index per (r, c) or -1
    max_shape: tuple[int, int]  # (Hmax, Wmax) over the batch

    @property
    def size(self) -> int:
        return len(self.count)

    def subset(self, idx: np.ndarray) -> "RobotBatch":
        """Robots `idx`, with this batch's padding (their state rows stay interchangeable)."""
        return RobotBatch(self.count[idx], self.edge[idx], self.edgef[idx], self.cell[idx],
                          self.lists[idx], self.pos0[idx], self.n_actuators[idx], self.ctrl[idx],
                          self.max_shape)


@dataclass(frozen=True)
class TerrainArrays:
    count: np.ndarray  # (6,)
    edge: np.ndarray  # (ET, 2) unified point indices (offset by PR); dynamic edges first, by group
    edgef: np.ndarray  # (ET, 2)
    cell: np.ndarray  # (CT, N_CELL_COLS) unified point indices; C_GROUP = deck group or -1
    fixed: np.ndarray  # (PT,)
    pos0: np.ndarray  # (PT, 2)
    dynamic: np.ndarray  # (max(1, D),) unified indices of the terrain points to integrate, by group
    point_group: np.ndarray  # (PT,) deck group of a dynamic point, -1 for the others
    groups: np.ndarray  # packed group table, see layout.group_table_offsets (always at least the header)
    n_groups: int
    influence_box: np.ndarray  # (G, 4) x0 x1 y0 y1 of the static cells touching a group's points
    static_width: float  # widest static surface cell's box (bound for the binary searches)
    objects: np.ndarray  # [n objects, then (first, end) unified point index - PR per object]

    def group_slices(self):
        """(dynamic-point ordinals, dynamic-edge indices, surface cells) of every group."""
        G, g = self.n_groups, self.groups
        gp, ge, gc, cl = group_table_offsets(G)
        return [(np.arange(g[gp + k], g[gp + k + 1]), np.arange(g[ge + k], g[ge + k + 1]),
                 g[cl + g[gc + k]: cl + g[gc + k + 1]]) for k in range(G)]


def _cell_table(obj: VoxelObject, point_offset: int, edge_index: np.ndarray | None = None) -> np.ndarray:
    """Cell table rows (see layout.CELL); `edge_index` maps the object's edge numbers to the
    kernel's edge order (identity when None)."""
    table = np.zeros((obj.n_cells, CELL.count), dtype=np.int32)
    table[:, CELL.tl:CELL.tl + 4] = obj.cell_corners + point_offset
    table[:, CELL.top_a:CELL.top_a + 8] = obj.side_ends.reshape(obj.n_cells, 8) + point_offset
    table[:, CELL.surface_sides] = (obj.side_surface * (1 << np.arange(4))).sum(axis=1)
    table[:, CELL.row] = obj.cell_rc[:, 0]
    table[:, CELL.col] = obj.cell_rc[:, 1]
    table[:, CELL.material] = obj.cell_type
    table[:, CELL.top_edge:CELL.top_edge + 4] = obj.cell_sides if edge_index is None else edge_index[obj.cell_sides]
    return table


def pack_robots(robots: list[VoxelObject]) -> RobotBatch:
    N = len(robots)
    PR = max(r.n_points for r in robots)
    ER = max(r.n_edges for r in robots)
    CR = max(r.n_cells for r in robots)
    count = np.zeros((N, 8), dtype=np.int32)
    Hmax = max(r.grid.shape[0] for r in robots)
    Wmax = max(r.grid.shape[1] for r in robots)
    A = max(1, max(len(r.actuator_cells) for r in robots))
    ctrl = np.full((N, A + Hmax * Wmax), -1, dtype=np.int32)
    edge = np.full((N, ER, 4), -1, dtype=np.int32)
    edgef = np.ones((N, ER, 2), dtype=np.float64)
    cell = np.zeros((N, CR, CELL.count), dtype=np.int32)
    lists = np.zeros((N, 2, CR), dtype=np.int32)
    pos0 = np.zeros((N, PR, 2), dtype=np.float64)
    n_act = np.zeros(N, dtype=np.int32)
    for b, r in enumerate(robots):
        surf, rigid = r.surface_cells, r.rigid_cells
        H, W = r.grid.shape
        count[b] = (r.n_points, r.n_edges, r.n_cells, len(surf), len(rigid), len(r.actuator_cells), H, W)
        ctrl[b, :len(r.actuator_cells)] = r.actuator_cells
        ctrl[b, A + r.cell_rc[:, 0] * W + r.cell_rc[:, 1]] = np.arange(r.n_cells)
        edge[b, :r.n_edges, :2] = r.edges
        for i, (e0, e1) in enumerate(r.actuator_edges):
            for e in (e0, e1):
                slot = 2 if edge[b, e, 2] < 0 else 3
                edge[b, e, slot] = i
        edgef[b, :r.n_edges, 0] = r.rest_length
        edgef[b, :r.n_edges, 1] = r.stiffness
        cell[b, :r.n_cells] = _cell_table(r, 0)
        cell[b, :, CELL.group] = -1  # robot cells belong to no deck group
        cell[b, :, CELL.object] = 0  # the robot is simulated object 0
        lists[b, 0, :len(surf)] = surf
        lists[b, 1, :len(rigid)] = rigid
        pos0[b, :r.n_points] = r.positions
        n_act[b] = len(r.actuator_cells)
    return RobotBatch(count, edge, edgef, cell, lists, pos0, n_act, ctrl, (Hmax, Wmax))


def pack_terrain(world: World, point_offset: int, coupled: tuple[tuple[int, int], ...] = ()) -> TerrainArrays:
    """Terrain topology, with the deformable part split into independent groups.

    Fixed points only matter through springs to movable points: the movable points and their
    fixed neighbours are integrated, and only edges with a movable end are sprung (others are
    exact no-ops for every movable point; fixed points' own increments are discarded anyway).
    Those points and edges fall into groups -- connected components through the sprung edges,
    e.g. the bridge's spans between two pillars -- that interact only by contact. The kernel
    can then leave a group that no robot is near on a shared trajectory (see ``deck``).
    Dynamic points and edges are ordered by group, keeping their order within a group.
    `coupled`: pairs of groups (numbered as without it) that touch each other when no robot is
    near (Traverser-v0's stacked blocks), merged into one group each: a lazy deck can then
    leave them on the shared trajectory together. The simulation of every point is the same
    with or without merging (a point's edges keep their order; contacts go in box order).
    """
    t = world.terrain
    surf = t.surface_cells
    movable = ~t.fixed
    edge_live = movable[t.edges].any(axis=1)
    live_edges = t.edges[edge_live]
    dyn = np.zeros(t.n_points, dtype=bool)
    dyn[live_edges.ravel()] = True
    dyn |= movable
    point_group = np.full(t.n_points, -1, dtype=np.int32)
    if dyn.any():
        label = connected_components(t.n_points, live_edges)
        dyn_label = label[dyn]
        _, first = np.unique(dyn_label, return_index=True)
        renumber = {int(dyn_label[i]): k for k, i in enumerate(np.sort(first))}
        point_group[dyn] = [renumber[int(x)] for x in dyn_label]
        if coupled:
            merged = connected_components(len(renumber), np.asarray(coupled, dtype=np.int64).reshape(-1, 2))
            dyn_group = merged[point_group[dyn]]
            _, first = np.unique(dyn_group, return_index=True)
            order = {int(dyn_group[i]): k for k, i in enumerate(np.sort(first))}
            point_group[dyn] = [order[int(x)] for x in dyn_group]
    G = int(point_group.max()) + 1
    dyn_idx = np.flatnonzero(dyn)
    dyn_idx = dyn_idx[np.argsort(point_group[dyn_idx], kind="stable")]
    live_idx = np.flatnonzero(edge_live)
    live_group = point_group[t.edges[live_idx]].max(axis=1)
    live_idx = live_idx[np.argsort(live_group, kind="stable")]
    order = np.concatenate([live_idx, np.flatnonzero(~edge_live)])

    edge_index = np.empty(len(order), dtype=np.int64)
    edge_index[order] = np.arange(len(order))
    cell = _cell_table(t, point_offset, edge_index)
    cell[:, CELL.object] = world.cell_component + 1  # simulated objects after the robot
    corner_group = point_group[t.cell_corners]  # (CT, 4)
    movable_corner_group = np.where(movable[t.cell_corners], corner_group, -1)
    cell_group = movable_corner_group.max(axis=1).astype(np.int32)
    cell[:, CELL.group] = cell_group
    surf_group = cell_group[surf]
    group_cells = [surf[surf_group == k] for k in range(G)]
    static_cells = surf[surf_group < 0]
    # static cells in the order of their box's left edge (ties by index): the kernel finds the
    # ones near a box by binary search
    corners_x = t.positions[t.cell_corners][:, :, 0]  # (CT, 4)
    static_x0 = corners_x[static_cells].min(axis=1)
    static_cells = static_cells[np.lexsort((static_cells, static_x0))]
    width = (corners_x[static_cells].max(axis=1) - corners_x[static_cells].min(axis=1))
    static_width = float(width.max()) * (1 + 1e-6) + 1e-9 if len(static_cells) else 0.0
    gp_start = np.concatenate([[0], np.cumsum(np.bincount(point_group[dyn_idx], minlength=G))])
    ge_start = np.concatenate([[0], np.cumsum(np.bincount(live_group, minlength=G))])
    gc_start = np.concatenate([[0], np.cumsum([len(c) for c in group_cells], dtype=np.int64)])
    # rigid world cells with a movable corner, in object and scan order (the Gauss-Seidel
    # projection, spec section 3.3 pass 2)
    rigid_cells = np.flatnonzero((t.cell_type == RIGID) & (cell_group >= 0))
    header = [G, len(static_cells), len(rigid_cells)]
    groups = np.concatenate([header, gp_start, ge_start, gc_start,
                             *group_cells, static_cells, rigid_cells]).astype(np.int32)
    # static cells that share a corner with a group: contact with them pushes the group's points
    influence = np.tile(np.array([np.inf, -np.inf, np.inf, -np.inf]), (G, 1))
    corners_xy = t.positions[t.cell_corners]  # (CT, 4, 2)
    for c in np.flatnonzero(cell_group < 0):
        for k in set(int(x) for x in corner_group[c] if x >= 0):
            xy = corners_xy[c]
            influence[k] = [min(influence[k, 0], xy[:, 0].min()), max(influence[k, 1], xy[:, 0].max()),
                            min(influence[k, 2], xy[:, 1].min()), max(influence[k, 3], xy[:, 1].max())]

    dynamic = dyn_idx.astype(np.int32) + point_offset
    count = np.zeros(6, dtype=np.int32)
    count[:4] = (t.n_points, t.n_edges, t.n_cells, len(surf))
    count[WORLD_COUNT.dynamic_points] = len(dynamic)
    count[WORLD_COUNT.dynamic_edges] = int(edge_live.sum())
    edgef = np.stack([t.rest_length, t.stiffness], axis=1).astype(np.float64)[order]
    return TerrainArrays(
        count=count,
        edge=(t.edges[order] + point_offset).astype(np.int32),
        edgef=np.ascontiguousarray(edgef),
        cell=cell,
        fixed=t.fixed.astype(np.int32),
        pos0=np.ascontiguousarray(t.positions),
        dynamic=dynamic if len(dynamic) else np.zeros(1, dtype=np.int32),
        point_group=point_group,
        groups=groups,
        n_groups=G,
        influence_box=influence,
        static_width=static_width,
        objects=np.array([len(world.objects)] + [i for r in world.point_ranges for i in r], dtype=np.int32),
    )


def static_keys(t: TerrainArrays, point_offset: int) -> np.ndarray:
    """The key of the static cells' binary search (`contacts.first_static`): each static surface
    cell's box left edge at the world's default placement, in the static list's order."""
    _, _, _, cl = group_table_offsets(t.n_groups)
    start = cl + int(t.groups[cl - 1])
    cells = t.groups[start:start + int(t.groups[1])]
    corners = t.cell[cells][:, CELL.tl:CELL.tl + 4] - point_offset
    return t.pos0[corners][..., 0].min(axis=1)


def pool_tables(tables: dict[str, np.ndarray], order: tuple[str, ...], per_instance: bool, dtype):
    """Concatenate tables (in the declared order) into one array; their offsets by name.

    Per instance: each table is (N, ...) and the pool (N, stride), instance-major."""
    if per_instance:
        n = len(next(iter(tables.values())))
        parts = [np.asarray(tables[k], dtype=dtype).reshape(n, -1) for k in order]
        sizes = [p.shape[1] for p in parts]
        pooled = np.ascontiguousarray(np.concatenate(parts, axis=1)).reshape(-1)
    else:
        parts = [np.asarray(tables[k], dtype=dtype).reshape(-1) for k in order]
        sizes = [len(p) for p in parts]
        pooled = np.ascontiguousarray(np.concatenate(parts))
    offsets = dict(zip(order, np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)))
    return pooled, offsets, int(sum(sizes))
