"""Packing of per-body topologies into padded, robot-index-outermost arrays for the kernels."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..envs.voxel_object import VoxelObject
from ..envs.worlds import World
from . import physics as P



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


@dataclass(frozen=True)
class TerrainArrays:
    count: np.ndarray  # (5,)
    edge: np.ndarray  # (ET, 2) unified point indices (offset by PR)
    edgef: np.ndarray  # (ET, 2)
    cell: np.ndarray  # (CT, N_CELL_COLS) unified point indices
    lists: np.ndarray  # (1, CT) surface cells
    fixed: np.ndarray  # (PT,)
    pos0: np.ndarray  # (PT, 2)
    dynamic: np.ndarray  # (max(1, D),) unified indices of the terrain points to integrate


def _cell_table(obj: VoxelObject, point_offset: int, edge_offset: int) -> np.ndarray:
    table = np.zeros((obj.n_cells, P.N_CELL_COLS), dtype=np.int32)
    table[:, P.C_CORNER:P.C_CORNER + 4] = obj.cell_corners + point_offset
    table[:, P.C_SIDE_END:P.C_SIDE_END + 8] = obj.side_ends.reshape(obj.n_cells, 8) + point_offset
    table[:, P.C_SURF] = (obj.side_surface * (1 << np.arange(4))).sum(axis=1)
    table[:, P.C_ROW] = obj.cell_rc[:, 0]
    table[:, P.C_COL] = obj.cell_rc[:, 1]
    table[:, P.C_TYPE] = obj.cell_type
    table[:, P.C_SIDE_EDGE:P.C_SIDE_EDGE + 4] = obj.cell_sides + edge_offset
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
    cell = np.zeros((N, CR, P.N_CELL_COLS), dtype=np.int32)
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
        cell[b, :r.n_cells] = _cell_table(r, 0, 0)
        lists[b, 0, :len(surf)] = surf
        lists[b, 1, :len(rigid)] = rigid
        pos0[b, :r.n_points] = r.positions
        n_act[b] = len(r.actuator_cells)
    return RobotBatch(count, edge, edgef, cell, lists, pos0, n_act, ctrl, (Hmax, Wmax))


def pack_terrain(world: World, point_offset: int) -> TerrainArrays:
    t = world.terrain
    surf = t.surface_cells
    # Fixed points only matter through springs to movable points: integrate the movable points
    # and their fixed neighbours, spring only edges with a movable end (others are exact no-ops
    # for every movable point; fixed points' own increments are discarded anyway).
    movable = ~t.fixed
    edge_live = movable[t.edges].any(axis=1)
    order = np.concatenate([np.flatnonzero(edge_live), np.flatnonzero(~edge_live)])
    dyn = np.zeros(t.n_points, dtype=bool)
    dyn[t.edges[edge_live].ravel()] = True
    dyn |= movable
    dynamic = np.flatnonzero(dyn).astype(np.int32) + point_offset
    count = np.zeros(6, dtype=np.int32)
    count[:4] = (t.n_points, t.n_edges, t.n_cells, len(surf))
    count[P.TC_DYN_POINTS] = len(dynamic)
    count[P.TC_DYN_EDGES] = int(edge_live.sum())
    edgef = np.stack([t.rest_length, t.stiffness], axis=1).astype(np.float64)[order]
    return TerrainArrays(
        count=count,
        edge=(t.edges[order] + point_offset).astype(np.int32),
        edgef=np.ascontiguousarray(edgef),
        cell=_cell_table(t, point_offset, 0),
        lists=surf.astype(np.int32).reshape(1, -1),
        fixed=t.fixed.astype(np.int32),
        pos0=np.ascontiguousarray(t.positions),
        dynamic=dynamic if len(dynamic) else np.zeros(1, dtype=np.int32),
    )
