"""Contact forces between cells, computed once per substep into POINT.contact_force
(spec section 4), and the overlap count of the instability rule (section 6).

Broad phase: the robot's surface cells are swept in order of their boxes' left edges (kept
nearly sorted between substeps by an insertion sort); the world's static surface cells near
the robot's box come from a binary search in their x order, its simulated movable cells from
the instance's list. Each overlapping pair runs EvoGym's test in both directions. Terrain
ties in the sweep order go by cell index, so the order of any subset of world cells is a
function of their boxes alone (a lazy deck's lists then see the eager run's order).
"""
from types import SimpleNamespace

import taichi as ti

from .layout import BOX, BOX_SLACK, CANDIDATES, CELL, DECK, INSTANCE, POINT, ROBOT_COUNT, ROBOT_LIST


def build_contacts(real, ix, geo, cl, deck, fm):
    @ti.func
    def resolve_point(point_state: ti.template(), robot_ints: ti.template(), world_ints: ti.template(),
                      instance_state: ti.template(), ph: ti.template(), d: ti.template(), b, m, k, p, r, weight):
        """Contact force of corner slot k (point p) of cell m inside cell r, added to the
        contact forces of p and of the ends of r's nearest crossed surface side (section 4,
        resolution)."""
        pp = cl.position(point_state, d, b, p)
        # the two sides of m meeting at corner k: TL->(top,left) TR->(top,right)
        # BR->(bottom,right) BL->(bottom,left)
        s0 = 0
        s1 = 3
        if k == 1:
            s1 = 1
        elif k == 2:
            s0 = 2
            s1 = 1
        elif k == 3:
            s0 = 2
        e0a = cl.position(point_state, d, b, cl.cell_col(robot_ints, world_ints, d, b, m, CELL.top_a + 2 * s0))
        e0b = cl.position(point_state, d, b, cl.cell_col(robot_ints, world_ints, d, b, m, CELL.top_b + 2 * s0))
        e1a = cl.position(point_state, d, b, cl.cell_col(robot_ints, world_ints, d, b, m, CELL.top_a + 2 * s1))
        e1b = cl.position(point_state, d, b, cl.cell_col(robot_ints, world_ints, d, b, m, CELL.top_b + 2 * s1))
        surf = cl.cell_col(robot_ints, world_ints, d, b, r, CELL.surface_sides)
        best = real(0.0)
        best_a = -1
        best_b = -1
        for s in range(4):
            if (surf >> s) & 1:
                ia = cl.cell_col(robot_ints, world_ints, d, b, r, CELL.top_a + 2 * s)
                ib = cl.cell_col(robot_ints, world_ints, d, b, r, CELL.top_b + 2 * s)
                qa = cl.position(point_state, d, b, ia)
                qb = cl.position(point_state, d, b, ib)
                if (geo.segments_intersect(e0a, e0b, qa, qb, ph.parallel_threshold)
                        or geo.segments_intersect(e1a, e1b, qa, qb, ph.parallel_threshold)):
                    base = qb - qa
                    blen = geo.length(base)
                    score = real(1000.0)
                    if blen >= ph.degenerate_length:
                        score = ti.abs(geo.cross(base, pp - qa)) / blen
                    if best_a < 0 or score < best:
                        best = score
                        best_a = ia
                        best_b = ib
        if best_a >= 0:
            if d.deck_mode != DECK.eager:
                deck.check_contact(robot_ints, world_ints, instance_state, d, b, m, r, p, best_a, best_b)
            base = cl.position(point_state, d, b, best_b) - cl.position(point_state, d, b, best_a)
            n = ti.Vector([-base[1], base[0]], dt=real)
            n = n / geo.length(n)
            normal = ph.contact_stiffness * (best + ph.contact_offset) * n
            vp = point_state[ix.point(d, b, POINT.vel_true, p)]
            va = point_state[ix.point(d, b, POINT.vel_true, best_a)]
            vb = point_state[ix.point(d, b, POINT.vel_true, best_b)]
            fp = normal - ph.point_damping * n.dot(vp) * n
            fa = -normal / real(2.0) - ph.edge_damping * n.dot(va) * n
            fb = -normal / real(2.0) - ph.edge_damping * n.dot(vb) * n
            tan = ti.Vector([-n[1], n[0]], dt=real)
            sigma = tan.dot(vp)
            if sigma < 0:
                tan = -tan
                sigma = -sigma
            mu = ph.friction * geo.length(normal)
            ff = ti.cast(-ph.friction_gain * mu * fm.tanh(sigma / mu) * tan, real)
            fp += ff
            fa -= ff / real(2.0)
            fb -= ff / real(2.0)
            for x in ti.static(range(3)):
                i, f = p, fp
                if ti.static(x == 1):
                    i, f = best_a, fa
                elif ti.static(x == 2):
                    i, f = best_b, fb
                at = ix.point(d, b, POINT.contact_force, i)
                point_state[at] = point_state[at] + (weight * f)

    @ti.func
    def corner_may_enter(pp, p, cr, w):
        """Whether corner p (at pp) of a cell may lie inside cell r (corners cr, box w): p is not
        one of r's corners, and pp is in r's box widened by BOX_SLACK. The one filter before the
        quad test; branch-free, so that it also serves the pair pre-test unrolled."""
        sl = real(BOX_SLACK)
        inside = (pp[0] >= w[0] - sl) & (pp[0] <= w[1] + sl) & (pp[1] >= w[2] - sl) & (pp[1] <= w[3] + sl)
        return inside & (p != cr[0]) & (p != cr[1]) & (p != cr[2]) & (p != cr[3])

    @ti.func
    def test_corners(point_state: ti.template(), robot_ints: ti.template(), world_ints: ti.template(),
                     instance_state: ti.template(), ph: ti.template(), d: ti.template(), b, m, r, cm, cr, w, weight):
        """EvoGym's test(M->R): each corner of m (indices cm) inside r (corners cr, box w) and
        not shared with r is resolved.

        A corner outside r's box (widened by BOX_SLACK) cannot be inside r, so the quad test is
        skipped for it. This only drops EvoGym's degenerate "on the infinite TL-BR line" hits
        far from the cell.
        """
        for k in range(4):  # a runtime loop: one copy of resolve_point per call site
            p = cm[k]
            pp = cl.position(point_state, d, b, p)
            if corner_may_enter(pp, p, cr, w):
                if geo.point_in_quad(pp, cl.position(point_state, d, b, cr[0]),
                                     cl.position(point_state, d, b, cr[1]),
                                     cl.position(point_state, d, b, cr[2]),
                                     cl.position(point_state, d, b, cr[3])):
                    resolve_point(point_state, robot_ints, world_ints, instance_state, ph, d, b, m, k, p, r,
                                  weight)

    @ti.func
    def corners_in_box(point_state: ti.template(), d: ti.template(), b, cm, cr, w):
        """Whether any corner of m (indices cm) may enter r (`corner_may_enter`), unrolled: a pair
        none of whose corners can (most neighbour pairs) costs eight comparisons instead of the
        resolution's loops."""
        hit = False
        for k in ti.static(range(4)):
            hit = hit | corner_may_enter(cl.position(point_state, d, b, cm[k]), cm[k], cr, w)
        return hit

    @ti.func
    def contact_pair(point_state: ti.template(), robot_ints: ti.template(), world_ints: ti.template(),
                     instance_state: ti.template(), ph: ti.template(), d: ti.template(), b, c1, c2, k1, k2, u, w,
                     weight):
        """Both directions of the test for an overlapping pair (corners k1, k2; boxes u, w)."""
        for direction in range(2):  # runtime, as above
            m, r, km, kr, box = c1, c2, k1, k2, w
            if direction == 1:
                m, r, km, kr, box = c2, c1, k2, k1, u
            test_corners(point_state, robot_ints, world_ints, instance_state, ph, d, b, m, r, km, kr, box, weight)

    @ti.func
    def first_static(world_reals: ti.template(), d: ti.template(), n_static, xmin):
        """First position in the x-sorted static surface cells whose key (box left edge at the
        world's default placement, `layout.WORLD_REAL_TABLES`) is >= xmin - static_shift: a
        placement moves static cells by at most static_shift from their keys, so no cell before
        it can reach xmin."""
        lo_q = 0
        hi_q = n_static
        while lo_q < hi_q:
            mid = (lo_q + hi_q) // 2
            if world_reals[d.world_real_table_static_keys + mid] < xmin:
                lo_q = mid + 1
            else:
                hi_q = mid
        return lo_q

    @ti.func
    def robot_surface_boxes(point_state: ti.template(), robot_ints: ti.template(), world_ints: ti.template(),
                            boxes: ti.template(), d: ti.template(), b):
        """Boxes of the robot's surface cells, and of the whole robot."""
        lo = ti.Vector([1e30, 1e30], dt=real)
        hi = ti.Vector([-1e30, -1e30], dt=real)
        for q in range(robot_ints[ix.robot_count(d, b, ROBOT_COUNT.surface)]):
            c = robot_ints[ix.robot_list(d, b, ROBOT_LIST.surface, q)]
            cl.update_cell_box(point_state, robot_ints, world_ints, boxes, d, b, c)
            lo[0] = ti.min(lo[0], boxes[ix.box(d, b, c, BOX.x0)])
            hi[0] = ti.max(hi[0], boxes[ix.box(d, b, c, BOX.x1)])
            lo[1] = ti.min(lo[1], boxes[ix.box(d, b, c, BOX.y0)])
            hi[1] = ti.max(hi[1], boxes[ix.box(d, b, c, BOX.y1)])
        return ti.Vector([lo[0], hi[0], lo[1], hi[1]], dt=real)

    @ti.func
    def near_world_cells(boxes: ti.template(), world_ints: ti.template(), world_reals: ti.template(),
                         candidates: ti.template(), instance_state: ti.template(), ph: ti.template(), d: ti.template(),
                         b, robot_box, static_list, n_static):
        """World cells whose box meets the robot's: static ones from a binary search in their x
        order, then the simulated movable ones. Returns their number."""
        n_near = 0
        q0 = first_static(world_reals, d, n_static, robot_box[0] - ph.static_width - ph.static_shift)
        for q in range(q0, n_static):
            if world_reals[d.world_real_table_static_keys + q] > robot_box[1] + ph.static_shift:
                break
            c = d.robot_cells + world_ints[static_list + q]
            w = cl.load_box(boxes, d, b, c)
            if geo.boxes_meet(robot_box, w):
                candidates[ix.candidate(d, b, CANDIDATES.near_world, n_near)] = c
                n_near += 1
        for q in range(instance_state[ix.instance(b, INSTANCE.n_world_surface)]):
            c = candidates[ix.candidate(d, b, CANDIDATES.world_sweep, q)]
            if geo.boxes_meet(robot_box, cl.load_box(boxes, d, b, c)):
                candidates[ix.candidate(d, b, CANDIDATES.near_world, n_near)] = c
                n_near += 1
        return n_near

    @ti.func
    def sort_sweeps(boxes: ti.template(), candidates: ti.template(), d: ti.template(), b, n_surf, n_world_surf):
        """Robot and world surface cells by their box's left edge (insertion sort, nearly
        sorted from the previous substep; world ties by cell index)."""
        for side in range(2):
            n_sort = n_surf
            if side == 1:
                n_sort = n_world_surf
            row = CANDIDATES.robot_sweep + side
            for q in range(1, n_sort):
                key = candidates[ix.candidate(d, b, row, q)]
                x = boxes[ix.box(d, b, key, BOX.x0)]
                j = q - 1
                while j >= 0:
                    prev = candidates[ix.candidate(d, b, row, j)]
                    xp = boxes[ix.box(d, b, prev, BOX.x0)]
                    if not (xp > x or (side == 1 and xp == x and prev > key)):
                        break
                    candidates[ix.candidate(d, b, row, j + 1)] = prev
                    j -= 1
                candidates[ix.candidate(d, b, row, j + 1)] = key

    @ti.func
    def cell_pairs(point_state: ti.template(), robot_ints: ti.template(), world_ints: ti.template(),
                   world_reals: ti.template(), instance_state: ti.template(), boxes: ti.template(),
                   candidates: ti.template(), ph: ti.template(), d: ti.template(), b,
                   n_surf, n_near, n_world_surf, static_list, n_static):
        """Every overlapping pair of cells, in four phases: 0 robot self-contact (sweep;
        doubled, and counted for the instability rule), 1 robot vs nearby world cells (once),
        2 simulated movable world cells among themselves (sweep), 3 movable world cells vs
        static ones; in phases 2 and 3 a pair within one simulated object is self-contact
        (doubled), a pair of two objects is visited once (section 4). Pairs of two static
        cells are skipped: they only push fixed points, which never move. One loop for all
        phases keeps a single inlined copy of the contact resolution (each copy adds ~3 s of
        compile time). Returns the robot's overlapping non-neighbour surface pairs."""
        close_pairs = 0
        for phase in range(4):
            n_outer = n_surf
            factor = real(2.0)
            if phase == 1:
                factor = real(1.0)
            elif phase >= 2:
                n_outer = n_world_surf
            for q1 in range(n_outer):
                c1 = 0
                lo2 = q1 + 1
                hi2 = n_surf
                if phase == 0:
                    c1 = candidates[ix.candidate(d, b, CANDIDATES.robot_sweep, q1)]
                elif phase == 1:
                    c1 = robot_ints[ix.robot_list(d, b, ROBOT_LIST.surface, q1)]
                    lo2 = 0
                    hi2 = n_near
                else:
                    c1 = candidates[ix.candidate(d, b, CANDIDATES.world_sweep, q1)]
                    hi2 = n_world_surf
                u = cl.load_box(boxes, d, b, c1)
                k1 = cl.cell_corners(robot_ints, world_ints, d, b, c1)
                if phase == 3:
                    lo2 = first_static(world_reals, d, n_static, u[0] - ph.static_width - ph.static_shift)
                    hi2 = n_static
                for q2 in range(lo2, hi2):
                    c2 = 0
                    if phase == 0:
                        c2 = candidates[ix.candidate(d, b, CANDIDATES.robot_sweep, q2)]
                    elif phase == 1:
                        c2 = candidates[ix.candidate(d, b, CANDIDATES.near_world, q2)]
                    elif phase == 2:
                        c2 = candidates[ix.candidate(d, b, CANDIDATES.world_sweep, q2)]
                    else:
                        c2 = d.robot_cells + world_ints[static_list + q2]
                    if phase == 3 and world_reals[d.world_real_table_static_keys + q2] > u[1] + ph.static_shift:
                        break  # sorted by key: no later static cell overlaps c1 in x
                    w = cl.load_box(boxes, d, b, c2)
                    if (phase == 0 or phase == 2) and w[0] > u[1]:
                        break  # sorted by left edge: no later cell overlaps c1 in x
                    if geo.boxes_meet(u, w):
                        if phase == 0:
                            r1, r2 = ix.robot_cell(d, b, c1, 0), ix.robot_cell(d, b, c2, 0)
                            dr = ti.abs(robot_ints[r1 + CELL.row] - robot_ints[r2 + CELL.row])
                            dc = ti.abs(robot_ints[r1 + CELL.col] - robot_ints[r2 + CELL.col])
                            if dr > 1 or dc > 1:
                                close_pairs += 1
                        k2 = cl.cell_corners(robot_ints, world_ints, d, b, c2)
                        weight = factor
                        if phase >= 2 and (world_ints[ix.world_cell(d, c1 - d.robot_cells, CELL.object)]
                                           != world_ints[ix.world_cell(d, c2 - d.robot_cells, CELL.object)]):
                            weight = real(1.0)  # two world objects: one visit, not a self-pair
                        if corners_in_box(point_state, d, b, k1, k2, w) | corners_in_box(point_state, d, b, k2,
                                                                                           k1, u):
                            contact_pair(point_state, robot_ints, world_ints, instance_state, ph, d, b,
                                         c1, c2, k1, k2, u, w, weight)
        return close_pairs

    return SimpleNamespace(robot_surface_boxes=robot_surface_boxes, near_world_cells=near_world_cells,
                           sort_sweeps=sort_sweeps, cell_pairs=cell_pairs)
