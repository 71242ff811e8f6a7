"""Reading the topology tables in the kernel: cells, boxes, and the points and edges an
instance simulates.

Cells, points and edges are numbered robot first, then world (`layout`); these helpers hide
which table a number lives in. Points and edges are looped over in two parts -- the robot's
(indexed directly) and the instance's simulated world ones (through its lists) -- so the
robot part needs no fixed-point test and no indirection.
"""
from types import SimpleNamespace

import taichi as ti

from .layout import BOX, CELL, EDGE_PARAM, POINT, ROBOT_EDGE

PARTS = (0, 1)  # 0: the robot's points / edges, 1: the instance's simulated world ones


def build_cells(real, ix):
    @ti.func
    def cell_col(robot_ints: ti.template(), world_ints: ti.template(), d: ti.template(), b, c, col):
        """Column `col` of cell c (a robot cell below d.robot_cells, else a world cell)."""
        v = 0
        if c < d.robot_cells:
            v = robot_ints[ix.robot_cell(d, b, c, col)]
        else:
            v = world_ints[ix.world_cell(d, c - d.robot_cells, col)]
        return v

    @ti.func
    def robot_corners(robot_ints: ti.template(), d: ti.template(), b, c):
        """Point indices TL, TR, BR, BL of robot cell c."""
        return ti.Vector([robot_ints[ix.robot_cell(d, b, c, CELL.tl + k)] for k in ti.static(range(4))],
                         dt=ti.i32)

    @ti.func
    def world_corners(world_ints: ti.template(), d: ti.template(), c):
        """Point indices TL, TR, BR, BL of world cell c (a cell number past the robot's)."""
        return ti.Vector([world_ints[ix.world_cell(d, c - d.robot_cells, CELL.tl + k)]
                          for k in ti.static(range(4))], dt=ti.i32)

    @ti.func
    def cell_corners(robot_ints: ti.template(), world_ints: ti.template(), d: ti.template(), b, c):
        v = ti.Vector([0, 0, 0, 0], dt=ti.i32)
        if c < d.robot_cells:
            v = robot_corners(robot_ints, d, b, c)
        else:
            v = world_corners(world_ints, d, c)
        return v

    @ti.func
    def position(point_state: ti.template(), d: ti.template(), b, i):
        return point_state[ix.point(d, b, POINT.pos, i)]

    @ti.func
    def load_box(boxes: ti.template(), d: ti.template(), b, c):
        return ti.Vector([boxes[ix.box(d, b, c, k)] for k in ti.static(range(BOX.count))], dt=real)

    @ti.func
    def update_cell_box(point_state: ti.template(), robot_ints: ti.template(), world_ints: ti.template(),
                        boxes: ti.template(), d: ti.template(), b, c):
        """Cell c's box: min and max of its corners (section 4, broad phase)."""
        corners = cell_corners(robot_ints, world_ints, d, b, c)
        p = position(point_state, d, b, corners[0])
        lo = p
        hi = p
        for k in ti.static(range(1, 4)):
            q = position(point_state, d, b, corners[k])
            lo = ti.min(lo, q)
            hi = ti.max(hi, q)
        boxes[ix.box(d, b, c, BOX.x0)] = lo[0]
        boxes[ix.box(d, b, c, BOX.x1)] = hi[0]
        boxes[ix.box(d, b, c, BOX.y0)] = lo[1]
        boxes[ix.box(d, b, c, BOX.y1)] = hi[1]

    @ti.func
    def is_fixed(world_ints: ti.template(), d: ti.template(), i):
        f = False
        if i >= d.robot_points:
            f = world_ints[d.world_table_fixed + i - d.robot_points] != 0
        return f

    @ti.func
    def point_group(world_ints: ti.template(), d: ti.template(), i):
        """Movable world group of point i (-1 for robot points and static world points)."""
        g = -1
        if i >= d.robot_points:
            g = world_ints[d.world_table_point_group + i - d.robot_points]
        return g

    @ti.func
    def part_count(part: ti.template(), n_robot, n_world):
        n = n_robot
        if ti.static(part == 1):
            n = n_world
        return n

    @ti.func
    def edge_of(part: ti.template(), robot_ints: ti.template(), robot_reals: ti.template(), world_ints: ti.template(),
                world_reals: ti.template(), world_lists: ti.template(), d: ti.template(), b, k, n_dynamic):
        """Ends, rest length, stiffness and state index of the k-th simulated edge of `part`
        (0: robot edge k; 1: the instance's k-th simulated world edge)."""
        ia, ib, e = 0, 0, k
        L0, stiffness = real(0.0), real(0.0)
        if ti.static(part == 0):
            ia = robot_ints[ix.robot_edge(d, b, k, ROBOT_EDGE.a)]
            ib = robot_ints[ix.robot_edge(d, b, k, ROBOT_EDGE.b)]
            L0 = robot_reals[ix.robot_edge_param(d, b, k, EDGE_PARAM.rest)]
            stiffness = robot_reals[ix.robot_edge_param(d, b, k, EDGE_PARAM.stiffness)]
        else:
            te = world_lists[ix.world_list(d, b, n_dynamic + k)]
            ia = world_ints[ix.world_edge(d, te, 0)]
            ib = world_ints[ix.world_edge(d, te, 1)]
            L0 = world_reals[ix.world_edge_param(d, te, EDGE_PARAM.rest)]
            stiffness = world_reals[ix.world_edge_param(d, te, EDGE_PARAM.stiffness)]
            e = d.robot_edges + te
        return ia, ib, L0, stiffness, e

    @ti.func
    def point_of(part: ti.template(), world_lists: ti.template(), d: ti.template(), b, k):
        """Point index of the k-th simulated point of `part` (robot point k, or the k-th
        simulated world point)."""
        i = k
        if ti.static(part == 1):
            i = world_lists[ix.world_list(d, b, k)]
        return i

    @ti.func
    def initial_position(robot_reals: ti.template(), world_reals: ti.template(), d: ti.template(), b, i, placement):
        """Point i at reset; the world points a placement moves come from the instance's
        `placement` (INSTANCE.placement) of the world's placements table."""
        p = ti.Vector([0.0, 0.0], dt=real)
        if i < d.robot_points:
            p = ti.Vector([robot_reals[ix.robot_initial(d, b, i, 0)], robot_reals[ix.robot_initial(d, b, i, 1)]],
                          dt=real)
        else:
            j = i - d.robot_points
            if j >= d.placed_lo and j < d.placed_hi:
                p = ti.Vector([world_reals[ix.placed_initial(d, placement, j, 0)],
                               world_reals[ix.placed_initial(d, placement, j, 1)]], dt=real)
            else:
                p = ti.Vector([world_reals[ix.world_initial(d, j, 0)], world_reals[ix.world_initial(d, j, 1)]],
                              dt=real)
        return p

    return SimpleNamespace(
        cell_col=cell_col, robot_corners=robot_corners, world_corners=world_corners, cell_corners=cell_corners,
        position=position, load_box=load_box, update_cell_box=update_cell_box, is_fixed=is_fixed,
        point_group=point_group, part_count=part_count, edge_of=edge_of, point_of=point_of,
        initial_position=initial_position)
