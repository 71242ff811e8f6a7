"""Edge-length projection after each RK4 step, on positions only (spec section 3.3): a
Jacobi pass keeping every edge within the band, then Gauss-Seidel on rigid cells' sides."""
from types import SimpleNamespace

import taichi as ti

from .cells import PARTS
from .layout import CELL, EDGE_PARAM, POINT, ROBOT_EDGE, ROBOT_LIST


def build_projection(real, ix, geo, cl, deck):
    @ti.func
    def project_edges(point_state: ti.template(), robot_ints: ti.template(), robot_reals: ti.template(),
                      world_ints: ti.template(), world_reals: ti.template(), world_lists: ti.template(),
                      ph: ti.template(), d: ti.template(), b, n_robot_points, n_robot_edges, n_world_points,
                      n_world_edges, n_dynamic):
        """Pass 1: every correction from the post-RK4 positions first (into POINT.force), then
        applied; fixed world points stay."""
        n_corr = 0
        lo_sq = ph.band_lo_sq
        hi_sq = ph.band_hi_sq
        for part in ti.static(PARTS):
            for k in range(cl.part_count(part, n_robot_edges, n_world_edges)):
                ia, ib, L0, stiffness, e = cl.edge_of(part, robot_ints, robot_reals, world_ints, world_reals,
                                                      world_lists, d, b, k, n_dynamic)
                dv = cl.position(point_state, d, b, ia) - cl.position(point_state, d, b, ib)
                L2 = dv.dot(dv)
                lim = real(0.0)
                # clearly inside the band (squared lengths, with margin): no correction, so the
                # square root is only taken near or outside the band
                if not (L2 > lo_sq * L0 * L0 and L2 < hi_sq * L0 * L0):
                    rho = geo.length(dv) / L0
                    if rho > real(1.0) + ph.band:
                        lim = real(1.0) + ph.band
                    elif rho < real(1.0) - ph.band:
                        lim = real(1.0) - ph.band
                if lim != 0:
                    n_corr += 1
                    L = geo.length(dv)
                    c = dv * (L - lim * L0) / (real(2.0) * L)
                    if ti.static(part == 0) or not cl.is_fixed(world_ints, d, ia):
                        fa = ix.point(d, b, POINT.force, ia)
                        point_state[fa] = point_state[fa] - (ph.band_factor * c)
                    if ti.static(part == 0) or not cl.is_fixed(world_ints, d, ib):
                        fb = ix.point(d, b, POINT.force, ib)
                        point_state[fb] = point_state[fb] + (ph.band_factor * c)
        if n_corr > 0:  # (POINT.force is zero everywhere otherwise)
            for part in ti.static(PARTS):
                for k in range(cl.part_count(part, n_robot_points, n_world_points)):
                    i = cl.point_of(part, world_lists, d, b, k)
                    at = ix.point(d, b, POINT.pos, i)
                    point_state[at] = point_state[at] + point_state[ix.point(d, b, POINT.force, i)]
                    point_state[ix.point(d, b, POINT.force, i)] = ti.Vector([0.0, 0.0], dt=real)

    @ti.func
    def project_rigid_side(point_state: ti.template(), ph: ti.template(), d: ti.template(), b, ia, ib, L0):
        """Pass 2 on one side: back within the rigid band, half the correction on each end."""
        dv = cl.position(point_state, d, b, ia) - cl.position(point_state, d, b, ib)
        L = geo.length(dv)
        lim = real(0.0)
        if L / L0 >= real(1.0) + ph.rigid_band:
            lim = real(1.0) + ph.rigid_band
        elif L / L0 <= real(1.0) - ph.rigid_band:
            lim = real(1.0) - ph.rigid_band
        if lim != 0:
            c2 = dv * (L - lim * L0) / (real(2.0) * L)
            pa = ix.point(d, b, POINT.pos, ia)
            pb = ix.point(d, b, POINT.pos, ib)
            point_state[pa] = point_state[pa] - (c2 / real(2.0))
            point_state[pb] = point_state[pb] + (c2 / real(2.0))

    @ti.func
    def project_rigid_cells(point_state: ti.template(), instance_state: ti.template(), robot_ints: ti.template(),
                            robot_reals: ti.template(), world_ints: ti.template(), world_reals: ti.template(),
                            ph: ti.template(), d: ti.template(), b, n_rigid, rigid_list, n_world_rigid):
        """Pass 2 (Gauss-Seidel) over rigid cells' sides, top, right, bottom, left: the robot's,
        then the world's in object and scan order (those of groups this instance simulates:
        two groups share no point, so skipping one does not change the others)."""
        for q in range(n_rigid):
            c = robot_ints[ix.robot_list(d, b, ROBOT_LIST.rigid, q)]
            for s in ti.static(range(4)):
                e = robot_ints[ix.robot_cell(d, b, c, CELL.top_edge + s)]
                project_rigid_side(point_state, ph, d, b, robot_ints[ix.robot_edge(d, b, e, ROBOT_EDGE.a)],
                                   robot_ints[ix.robot_edge(d, b, e, ROBOT_EDGE.b)],
                                   robot_reals[ix.robot_edge_param(d, b, e, EDGE_PARAM.rest)])
        for q in range(n_world_rigid):
            tc = world_ints[rigid_list + q]
            if deck.group_simulated(instance_state, d, b, world_ints[ix.world_cell(d, tc, CELL.group)]):
                for s in ti.static(range(4)):
                    te = world_ints[ix.world_cell(d, tc, CELL.top_edge + s)]
                    project_rigid_side(point_state, ph, d, b, world_ints[ix.world_edge(d, te, 0)],
                                       world_ints[ix.world_edge(d, te, 1)],
                                       world_reals[ix.world_edge_param(d, te, EDGE_PARAM.rest)])

    return SimpleNamespace(project_edges=project_edges, project_rigid_cells=project_rigid_cells)
