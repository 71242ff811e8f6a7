"""Batched EvoGym physics in Taichi.

Layout: every array is indexed by robot instance first. Points of one instance form one
index space -- the robot's points ``[0, PR)`` (padded to the batch's largest body) followed
by the terrain's points ``[PR, PR + PT)``; edges and cells likewise (robot first, terrain
after). Static terrain topology is shared by all instances; terrain *state* is per instance
(the bridge deck moves). Each instance is advanced by one thread through whole env steps
with plain serial loops, so results never depend on the batch or on thread scheduling.

One call of ``advance`` runs many env steps (30 substeps each) for every instance, with the
controller evaluated in-kernel at every decision.

The kernels take every per-instance array flattened to one dimension and index it through
the helpers ``ip``, ``ie``, ``ibx``, ... with the extents held in registers (``Dims``, read
once per instance): indexing a multi-dimensional ndarray reloads its extents from the
argument block after every store (LLVM cannot rule out aliasing), which made the spring
loop about 1.5x slower.
"""


from functools import lru_cache

import numpy as np
import taichi as ti

# --- slots of the per-point state array  pstate[b, slot, point] -------------------------
POS, VEL, VTRUE, PLAST, FC, P0, V0, DP, DV, FRC = range(10)
N_PSLOTS = 10
# --- slots of the per-edge state array   estate[b, slot, edge] --------------------------
LEQ, GOAL = 0, 1
# --- columns of the cell tables r_cell[b, c, :] and t_cell[c, :] ------------------------
C_CORNER = 0  # 4 point indices TL, TR, BR, BL
C_SIDE_END = 4  # 8 point indices: (a, b) of top, right, bottom, left in stored orientation
C_SURF = 12  # bit s set when side s is a surface side
C_ROW, C_COL, C_TYPE = 13, 14, 15
C_SIDE_EDGE = 16  # 4 edge indices top, right, bottom, left
C_GROUP = 20  # terrain: deck group of the cell's movable corners, -1 for a static cell
C_OBJECT = 21  # simulated object (0 the robot, then the world's connected components)
N_CELL_COLS = 22
# --- columns of r_edge[b, e, :] ----------------------------------------------------------
E_A, E_B, E_DRV0, E_DRV1 = 0, 1, 2, 3
# --- r_count[b, :] -----------------------------------------------------------------------
RC_POINTS, RC_EDGES, RC_CELLS, RC_SURF, RC_RIGID, RC_ACT, RC_H, RC_W = range(8)
N_RCOUNT = 8
# --- t_count[:] ----------------------------------------------------------------------------
# TC_DYN_POINTS: terrain points that can influence a movable point (movable ones and fixed
# ones sharing an edge with a movable one); TC_DYN_EDGES: edges with a movable end.
TC_POINTS, TC_EDGES, TC_CELLS, TC_SURF, TC_DYN_POINTS, TC_DYN_EDGES = range(6)
# --- istate[b, :] (episode bookkeeping) --------------------------------------------------
# I_ACTIVE: bit mask of the deck groups simulated by this instance; I_VIOL: a lazy-deck
# assumption failed (the instance is re-run eagerly); I_NTP / I_NTE / I_NTS: lengths of the
# instance's active terrain point, edge and surface-cell lists.
I_T, I_DONE, I_GOAL, I_UNSTABLE, I_ACTIVE, I_VIOL, I_NTP, I_NTE, I_NTS = range(9)
N_ISTATE = 9
# --- per-object read-back obj_state[b, object, :] at the end of every env step (object 0 is
# the robot, then the world objects in simulation order)
RB_COM_X, RB_COM_Y, RB_VEL_X, RB_VEL_Y, RB_ORIENTATION = range(5)
N_READBACK = 5
# --- deck modes (runtime): every group simulated per instance; untouched groups read from a
# shared trajectory; or record that trajectory (and flag contacts coupling two groups)
DECK_EAGER, DECK_LAZY, DECK_RECORD = 0, 1, 2
LAZY_MARGIN = 0.05  # a group is taken over when a robot's box comes this close to its box
MAX_GROUPS = 30  # groups per terrain in the I_ACTIVE bit mask
# --- controller kinds (compile-time) -----------------------------------------------------
CTRL_OPEN_LOOP, CTRL_FIXED, CTRL_MODULAR, CTRL_GLOBAL = 0, 1, 2, 3
DECISION_PERIOD = 5
N_HIDDEN = 32
N_FEATURES = 8
# --- layout of the per-instance float scratch  scratch[b, :] -------------------------------
# [0, 3*CR): per robot cell volume, vx, vy; then N_HIDDEN hidden units; then A multipliers;
# then the current network input vector
# --- extents of the flattened arrays, in the kernels' `dims` argument ----------------------
# D_N instances; D_P points, D_E edges, D_NB box rows per instance; D_CR, D_PR, D_ER robot
# cells, points, edges (padded); D_K candidate-list width; D_NA active-terrain-list width;
# D_RL robot-list width; D_NS scratch width; D_NW weights per instance; D_NC controller-table
# width; D_TG groups in the recorded box trace; D_T episode length (com_trace rows - 1)
(D_N, D_P, D_E, D_NB, D_CR, D_PR, D_ER, D_K, D_NA, D_RL, D_NS, D_NW, D_NC, D_TG,
 D_T) = range(15)
N_DIMS = 15


def tg_offsets(n_groups: int):
    """Offsets in the packed group table: [G, n_static, n_rigid, point starts (G+1), edge starts (G+1),
    cell starts (G+1), group surface cells..., static surface cells...]."""
    gp = 3
    ge = gp + n_groups + 1
    gc = ge + n_groups + 1
    cl = gc + n_groups + 1
    return gp, ge, gc, cl




def kernel_dims(n, n_points, n_edges, n_box_rows, robot_cells, robot_points, robot_edges,
                cand_width, act_width, list_width, scratch_width, weights_width, ctrl_width,
                trace_groups, episode_steps):
    """The `dims` argument of the kernels (the extents of their flattened arrays)."""
    v = [0] * N_DIMS
    v[D_N], v[D_P], v[D_E], v[D_NB] = n, n_points, n_edges, n_box_rows
    v[D_CR], v[D_PR], v[D_ER] = robot_cells, robot_points, robot_edges
    v[D_K], v[D_NA], v[D_RL], v[D_NS] = cand_width, act_width, list_width, scratch_width
    v[D_NW], v[D_NC], v[D_TG], v[D_T] = weights_width, ctrl_width, trace_groups, episode_steps
    return np.asarray(v, dtype=np.int32)


CPU_SPREAD = 512  # Taichi's minimal CPU block range (make_cpu_multithreaded_range_for)
DT = 1e-4
SUBSTEPS = 30
GRAVITY = 110.0
DRAG = 0.1
REBASE = 0.006
GROUND_K = 1.4e7
CONTACT_K = 2.1e6
CONTACT_OFFSET = 0.005
BOX_SLACK = 1e-9  # widening of a cell's box before the exact point-in-quad test


@lru_cache(maxsize=None)
def episode_kernels(precision: str, arch: str = "cpu"):
    """The compile-once episode kernel ``advance`` (which also resets, see its `reset`
    argument) for one float precision ('f64' or 'f32') and arch."""
    real = ti.f64 if precision == "f64" else ti.f32
    # One instance per thread. Taichi's CPU backend splits a parallel range into one contiguous
    # block per thread but never smaller than 512 iterations, so a batch below 513 robots would
    # run on one thread: on CPU the parallel range is spread by CPU_SPREAD and only every
    # CPU_SPREAD-th iteration does work (the idle ones cost nanoseconds).
    spread = CPU_SPREAD if arch == "cpu" else 1
    block_dim = 1 if arch == "cpu" else 64
    vec2 = ti.types.vector(2, real)
    nd_v = ti.types.ndarray(dtype=vec2)
    nd_f = ti.types.ndarray(dtype=real)
    nd_i = ti.types.ndarray(dtype=ti.i32)

    # points and edges are looped over in two parts: the robot's (indexed directly), then the
    # instance's active terrain ones (through its lists)
    PARTS = (0, 1)
    group_offsets = ti.func(tg_offsets)  # the same table layout, in Taichi scope
    Dims = ti.types.struct(P=ti.i32, E=ti.i32, NB=ti.i32, CR=ti.i32, PR=ti.i32, ER=ti.i32,
                           K=ti.i32, NA=ti.i32, RL=ti.i32, NS=ti.i32, NW=ti.i32, NC=ti.i32,
                           TG=ti.i32, T=ti.i32)

    @ti.func
    def load_dims(dims: ti.template()):
        """The extents as locals (registers), read once per instance."""
        return Dims(P=dims[D_P], E=dims[D_E], NB=dims[D_NB], CR=dims[D_CR], PR=dims[D_PR],
                    ER=dims[D_ER], K=dims[D_K], NA=dims[D_NA], RL=dims[D_RL], NS=dims[D_NS],
                    NW=dims[D_NW], NC=dims[D_NC], TG=dims[D_TG], T=dims[D_T])

    @ti.func
    def ip(d, b, slot, i):  # pstate[b, slot, i]
        return (b * N_PSLOTS + slot) * d.P + i

    @ti.func
    def ie(d, b, slot, e):  # estate[b, slot, e]
        return (b * 2 + slot) * d.E + e

    @ti.func
    def ibx(d, b, c, k):  # boxes[b, c, k]
        return (b * d.NB + c) * 4 + k

    @ti.func
    def irc(d, b, c, col):  # r_cell[b, c, col]
        return (b * d.CR + c) * N_CELL_COLS + col

    @ti.func
    def ire(d, b, e, col):  # r_edge[b, e, col]
        return (b * d.ER + e) * 4 + col

    @ti.func
    def iref(d, b, e, col):  # r_edgef[b, e, col]
        return (b * d.ER + e) * 2 + col

    @ti.func
    def irl(d, b, row, q):  # r_list[b, row, q]
        return (b * 2 + row) * d.RL + q

    @ti.func
    def icd(d, b, row, q):  # cand[b, row, q]
        return (b * 3 + row) * d.K + q

    @ti.func
    def itb(d, t, g, col):  # trace_box[t, g, col]
        return (t * d.TG + g) * 8 + col

    @ti.func
    def length(v):
        """|v| in the kernel's precision (Vector.norm() adds a default-precision epsilon)."""
        return ti.sqrt(v.dot(v))

    @ti.func
    def cross(u, w):
        return u[0] * w[1] - u[1] * w[0]

    @ti.func
    def cell_col(r_cell: ti.template(), t_cell: ti.template(), d, b, c, col, CR):
        v = 0
        if c < CR:
            v = r_cell[irc(d, b, c, col)]
        else:
            v = t_cell[(c - CR) * N_CELL_COLS + col]
        return v

    @ti.func
    def segments_intersect(a1, b1, a2, b2):
        d1 = b1 - a1
        d2 = b2 - a2
        det = d2[0] * d1[1] - d1[0] * d2[1]
        hit = False
        if ti.abs(det) >= real(1e-4):
            dx = a2[0] - a1[0]
            dy = a2[1] - a1[1]
            t = (d2[0] * dy - d2[1] * dx) / det
            s = (d1[0] * dy - d1[1] * dx) / det
            hit = t >= 0 and t <= 1 and s >= 0 and s <= 1
        return hit

    @ti.func
    def point_in_cell(pstate: ti.template(), d, b, p, q_tl, q_tr, q_br, q_bl):
        pp = pstate[ip(d, b, POS, p)]
        u_tl = pstate[ip(d, b, POS, q_tl)] - pp
        u_tr = pstate[ip(d, b, POS, q_tr)] - pp
        u_br = pstate[ip(d, b, POS, q_br)] - pp
        u_bl = pstate[ip(d, b, POS, q_bl)] - pp
        alpha = cross(u_tl, u_tr)
        beta = cross(u_tr, u_br)
        gamma = cross(u_br, u_tl)
        delta = cross(u_tl, u_bl)
        eps = cross(u_bl, u_br)
        return (gamma * alpha >= 0 and gamma * beta >= 0) or (gamma * delta >= 0 and gamma * eps >= 0)

    @ti.func
    def is_fixed(t_fixed: ti.template(), i, PR):
        f = False
        if i >= PR:
            f = t_fixed[i - PR] != 0
        return f

    @ti.func
    def point_group(t_group: ti.template(), i, PR):
        g = -1
        if i >= PR:
            g = t_group[i - PR]
        return g

    @ti.func
    def check_contact(r_cell: ti.template(), t_cell: ti.template(), istate: ti.template(),
                      t_group: ti.template(), deck_mode, d, b, CR, PR, m, r, p, pa, pb):
        """Lazy deck: a contact pushing a point of a group left on the shared trajectory breaks
        that trajectory. Recording: a contact whose points span two groups couples them."""
        if deck_mode == DECK_LAZY:
            active = istate[b * N_ISTATE + I_ACTIVE]
            for x in ti.static(range(3)):
                i = p
                if x == 1:
                    i = pa
                elif x == 2:
                    i = pb
                g = point_group(t_group, i, PR)
                if g >= 0 and ((active >> g) & 1) == 0:
                    istate[b * N_ISTATE + I_VIOL] = 1
        elif deck_mode == DECK_RECORD:
            g0 = -1
            for x in ti.static(range(5)):
                g = -1
                if ti.static(x == 0):
                    g = point_group(t_group, p, PR)
                elif ti.static(x == 1):
                    g = point_group(t_group, pa, PR)
                elif ti.static(x == 2):
                    g = point_group(t_group, pb, PR)
                elif ti.static(x == 3):
                    g = cell_col(r_cell, t_cell, d, b, m, C_GROUP, CR)
                else:
                    g = cell_col(r_cell, t_cell, d, b, r, C_GROUP, CR)
                if g >= 0:
                    if g0 < 0:
                        g0 = g
                    elif g != g0:
                        istate[b * N_ISTATE + I_VIOL] = 1

    @ti.func
    def resolve_point(pstate: ti.template(), r_cell: ti.template(), t_cell: ti.template(),
                      istate: ti.template(), t_group: ti.template(),
                      deck_mode, d, b, CR, PR, m, k, p, r, factor):
        """Contact force of corner slot k (point p) of cell m inside cell r, added to FC."""
        pp = pstate[ip(d, b, POS, p)]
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
        e0a = pstate[ip(d, b, POS, cell_col(r_cell, t_cell, d, b, m, C_SIDE_END + 2 * s0, CR))]
        e0b = pstate[ip(d, b, POS, cell_col(r_cell, t_cell, d, b, m, C_SIDE_END + 2 * s0 + 1, CR))]
        e1a = pstate[ip(d, b, POS, cell_col(r_cell, t_cell, d, b, m, C_SIDE_END + 2 * s1, CR))]
        e1b = pstate[ip(d, b, POS, cell_col(r_cell, t_cell, d, b, m, C_SIDE_END + 2 * s1 + 1, CR))]
        surf = cell_col(r_cell, t_cell, d, b, r, C_SURF, CR)
        best = real(0.0)
        best_a = -1
        best_b = -1
        for s in range(4):
            if (surf >> s) & 1:
                ia = cell_col(r_cell, t_cell, d, b, r, C_SIDE_END + 2 * s, CR)
                ib = cell_col(r_cell, t_cell, d, b, r, C_SIDE_END + 2 * s + 1, CR)
                qa = pstate[ip(d, b, POS, ia)]
                qb = pstate[ip(d, b, POS, ib)]
                if segments_intersect(e0a, e0b, qa, qb) or segments_intersect(e1a, e1b, qa, qb):
                    base = qb - qa
                    blen = length(base)
                    score = real(1000.0)
                    if blen >= real(1e-6):
                        score = ti.abs(cross(base, pp - qa)) / blen
                    if best_a < 0 or score < best:
                        best = score
                        best_a = ia
                        best_b = ib
        if best_a >= 0:
            if deck_mode != DECK_EAGER:
                check_contact(r_cell, t_cell, istate, t_group, deck_mode, d, b, CR, PR, m, r, p,
                              best_a, best_b)
            base = pstate[ip(d, b, POS, best_b)] - pstate[ip(d, b, POS, best_a)]
            n = ti.Vector([-base[1], base[0]], dt=real)
            n = n / length(n)
            normal = real(CONTACT_K) * (best + real(CONTACT_OFFSET)) * n
            vp = pstate[ip(d, b, VTRUE, p)]
            va = pstate[ip(d, b, VTRUE, best_a)]
            vb = pstate[ip(d, b, VTRUE, best_b)]
            fp = normal - real(140.0) * n.dot(vp) * n
            fa = -normal / real(2.0) - real(70.0) * n.dot(va) * n
            fb = -normal / real(2.0) - real(70.0) * n.dot(vb) * n
            tan = ti.Vector([-n[1], n[0]], dt=real)
            sigma = tan.dot(vp)
            if sigma < 0:
                tan = -tan
                sigma = -sigma
            mu = real(0.2) * length(normal)
            ff = ti.cast(-real(1200.0) * mu * ti.tanh(sigma / mu) * tan, real)
            fp += ff
            fa -= ff / real(2.0)
            fb -= ff / real(2.0)
            pstate[ip(d, b, FC, p)] = pstate[ip(d, b, FC, p)] + (factor * fp)
            pstate[ip(d, b, FC, best_a)] = pstate[ip(d, b, FC, best_a)] + (factor * fa)
            pstate[ip(d, b, FC, best_b)] = pstate[ip(d, b, FC, best_b)] + (factor * fb)

    @ti.func
    def initial_position(r_pos0: ti.template(), t_pos0: ti.template(), d, b, i):
        p = ti.Vector([0.0, 0.0], dt=real)
        if i < d.PR:
            p = r_pos0[b, i]
        else:
            p = t_pos0[i - d.PR]
        return p

    @ti.func
    def object_readback(pstate: ti.template(), r_pos0: ti.template(), t_pos0: ti.template(),
                        obj_state: ti.template(), d, b, o, n_objects, lo, hi):
        """Centre of mass, its velocity (mean of the points' RK4 velocities) and EvoGym's
        orientation estimate of the object with points [lo, hi), into obj_state[b, o, 0:5].

        Orientation (EvoGym's Environment::object_orientation_at_time): the mean angle between
        each point's offset from the COM now and at reset, weighted by the offset's length at
        reset, reflected to 2*pi - angle when the summed cross product is positive.
        """
        n = ti.cast(hi - lo, real)
        com = ti.Vector([0.0, 0.0], dt=real)
        com0 = ti.Vector([0.0, 0.0], dt=real)
        vel = ti.Vector([0.0, 0.0], dt=real)
        for i in range(lo, hi):
            com += pstate[ip(d, b, POS, i)]
            vel += pstate[ip(d, b, VEL, i)]
            com0 += initial_position(r_pos0, t_pos0, d, b, i)
        com = com / n
        com0 = com0 / n
        vel = vel / n
        weighted = real(0.0)
        total = real(0.0)
        cross_sum = real(0.0)
        for i in range(lo, hi):
            r = pstate[ip(d, b, POS, i)] - com
            r0 = initial_position(r_pos0, t_pos0, d, b, i) - com0
            m = length(r)
            m0 = length(r0)
            u = r
            u0 = r0
            if m > 0:
                u = r / m
            if m0 > 0:
                u0 = r0 / m0
            dot = u.dot(u0)
            if m * m0 < real(1e-7):
                dot = real(0.99999)
            if dot > real(1.0):
                dot = real(0.99999)
            if dot < real(-1.0):
                dot = real(-0.99999)
            weighted += ti.acos(dot) * m0
            total += m0
            cross_sum += u[0] * u0[1] - u[1] * u0[0]
        angle = weighted / total
        if cross_sum > 0:
            angle = real(2.0 * 3.1415926) - angle
        row = (b * (n_objects + 1) + o) * N_READBACK
        obj_state[row + RB_COM_X] = com[0]
        obj_state[row + RB_COM_Y] = com[1]
        obj_state[row + RB_VEL_X] = vel[0]
        obj_state[row + RB_VEL_Y] = vel[1]
        obj_state[row + RB_ORIENTATION] = angle

    @ti.func
    def objects_readback(pstate: ti.template(), r_pos0: ti.template(), t_pos0: ti.template(),
                         t_objects: ti.template(), obj_state: ti.template(), d, b, nr):
        """Read-back of the robot (object 0) and of every world object (t_objects: count, then
        (first, end) terrain point indices per object)."""
        n_objects = t_objects[0]
        object_readback(pstate, r_pos0, t_pos0, obj_state, d, b, 0, n_objects, 0, nr)
        for o in range(n_objects):
            object_readback(pstate, r_pos0, t_pos0, obj_state, d, b, o + 1, n_objects,
                            d.PR + t_objects[1 + 2 * o], d.PR + t_objects[2 + 2 * o])

    @ti.func
    def rigid_side_projection(pstate: ti.template(), d, b, ia, ib, L0):
        """Keep a rigid cell's side within 3 % of its rest length (spec section 3.3, pass 2)."""
        dv = pstate[ip(d, b, POS, ia)] - pstate[ip(d, b, POS, ib)]
        L = length(dv)
        lim = real(0.0)
        if L / L0 >= real(1.03):
            lim = real(1.03)
        elif L / L0 <= real(0.97):
            lim = real(0.97)
        if lim != 0:
            c2 = dv * (L - lim * L0) / (real(2.0) * L)
            pstate[ip(d, b, POS, ia)] = pstate[ip(d, b, POS, ia)] - (c2 / real(2.0))
            pstate[ip(d, b, POS, ib)] = pstate[ip(d, b, POS, ib)] + (c2 / real(2.0))

    @ti.func
    def robot_corners(r_cell: ti.template(), d, b, c):
        """Point indices TL, TR, BR, BL of robot cell c."""
        return ti.Vector([r_cell[irc(d, b, c, C_CORNER + k)] for k in ti.static(range(4))], dt=ti.i32)

    @ti.func
    def terrain_corners(t_cell: ti.template(), c, CR):
        """Point indices TL, TR, BR, BL of terrain cell c (a cell index past the robot's CR)."""
        return ti.Vector([t_cell[(c - CR) * N_CELL_COLS + C_CORNER + k] for k in ti.static(range(4))],
                         dt=ti.i32)

    @ti.func
    def cell_corners(r_cell: ti.template(), t_cell: ti.template(), d, b, c, CR):
        v = ti.Vector([0, 0, 0, 0], dt=ti.i32)
        if c < CR:
            v = robot_corners(r_cell, d, b, c)
        else:
            v = terrain_corners(t_cell, c, CR)
        return v

    @ti.func
    def load_box(boxes: ti.template(), d, b, c):
        return ti.Vector([boxes[ibx(d, b, c, k)] for k in ti.static(range(4))], dt=real)

    @ti.func
    def boxes_meet(u, w):
        return u[0] <= w[1] and w[0] <= u[1] and u[2] <= w[3] and w[2] <= u[3]

    @ti.func
    def test_corners(pstate: ti.template(), r_cell: ti.template(), t_cell: ti.template(),
                     istate: ti.template(), t_group: ti.template(), deck_mode, d, b, CR, PR,
                     m, r, cm, cr, w, factor):
        """EvoGym's test(M->R): each corner of m (indices cm) inside r (corners cr, box w) and
        not shared with r is resolved.

        A corner outside r's box (widened by BOX_SLACK) cannot be inside r, so the quad test is
        skipped for it. This only drops EvoGym's degenerate "on the infinite TL-BR line" hits
        far from the cell.
        """
        sl = real(BOX_SLACK)
        for k in range(4):  # a runtime loop: one copy of resolve_point per call site
            p = cm[k]
            if p != cr[0] and p != cr[1] and p != cr[2] and p != cr[3]:  # shared: no contact
                pp = pstate[ip(d, b, POS, p)]
                if pp[0] >= w[0] - sl and pp[0] <= w[1] + sl and pp[1] >= w[2] - sl and pp[1] <= w[3] + sl:
                    if point_in_cell(pstate, d, b, p, cr[0], cr[1], cr[2], cr[3]):
                        resolve_point(pstate, r_cell, t_cell, istate, t_group, deck_mode,
                                      d, b, CR, PR, m, k, p, r, factor)

    @ti.func
    def contact_pair(pstate: ti.template(), r_cell: ti.template(), t_cell: ti.template(),
                     istate: ti.template(), t_group: ti.template(), deck_mode, d, b, CR, PR,
                     c1, c2, k1, k2, u, w, factor):
        """Both directions of the test for an overlapping pair (corners k1, k2; boxes u, w)."""
        for direction in range(2):  # runtime, as above
            m, r, km, kr, box = c1, c2, k1, k2, w
            if direction == 1:
                m, r, km, kr, box = c2, c1, k2, k1, u
            test_corners(pstate, r_cell, t_cell, istate, t_group, deck_mode, d, b, CR, PR,
                         m, r, km, kr, box, factor)

    @ti.func
    def cell_box(pstate: ti.template(), r_cell: ti.template(), t_cell: ti.template(),
                 boxes: ti.template(), d, b, c, CR):
        corners = cell_corners(r_cell, t_cell, d, b, c, CR)
        p = pstate[ip(d, b, POS, corners[0])]
        lo = p
        hi = p
        for k in ti.static(range(1, 4)):
            q = pstate[ip(d, b, POS, corners[k])]
            lo = ti.min(lo, q)
            hi = ti.max(hi, q)
        boxes[ibx(d, b, c, 0)] = lo[0]
        boxes[ibx(d, b, c, 1)] = hi[0]
        boxes[ibx(d, b, c, 2)] = lo[1]
        boxes[ibx(d, b, c, 3)] = hi[1]

    @ti.func
    def group_reached(boxes: ti.template(), trace_box: ti.template(), d, b, t, g, mask, GB, G,
                      rbox, robot_col, grow):
        """Whether the robot's box rbox (x0, x1, y0, y1) meets group g's recorded box for step t
        (columns robot_col..+3 of trace_box), or an active group's cells' box meets g's cells'
        box (columns 0..3), both recorded boxes grown by `grow`."""
        widen = ti.Vector([-grow, grow, -grow, grow], dt=real)
        reached = boxes_meet(rbox, recorded_box(trace_box, d, t, g, robot_col) + widen)
        for h in range(G):
            if ((mask >> h) & 1) != 0:
                reached = reached or boxes_meet(load_box(boxes, d, b, GB + h),
                                                recorded_box(trace_box, d, t, g, 0) + widen)
        return reached

    @ti.func
    def recorded_box(trace_box: ti.template(), d, t, g, col):
        return ti.Vector([trace_box[itb(d, t, g, col + k)] for k in ti.static(range(4))], dt=real)

    @ti.func
    def first_static(boxes: ti.template(), t_groups: ti.template(), d, b, SL, n_static, CR, xmin):
        """First position in the x-sorted static surface cells whose box starts at >= xmin."""
        lo_q = 0
        hi_q = n_static
        while lo_q < hi_q:
            mid = (lo_q + hi_q) // 2
            if boxes[ibx(d, b, CR + t_groups[SL + mid], 0)] < xmin:
                lo_q = mid + 1
            else:
                hi_q = mid
        return lo_q

    @ti.func
    def activate(pstate: ti.template(), istate: ti.template(), act: ti.template(), cand: ti.template(),
                 boxes: ti.template(), r_cell: ti.template(), t_cell: ti.template(),
                 t_groups: ti.template(), t_dyn: ti.template(), trace_state: ti.template(),
                 d, b, g, t, CR, nt, copy: ti.template()):
        """Start simulating deck group g in instance b: append its points, edges and surface
        cells to the instance's active lists; with `copy`, take its state at env step t from
        the shared trajectory (which it has followed exactly so far)."""
        GP, GE, GC, CL = group_offsets(t_groups[0])
        n_p = istate[b * N_ISTATE + I_NTP]
        for j in range(t_groups[GP + g], t_groups[GP + g + 1]):
            i = t_dyn[j]
            if ti.static(copy):
                z = ti.Vector([0.0, 0.0], dt=real)
                pstate[ip(d, b, POS, i)] = trace_state[t, 0, j]
                pstate[ip(d, b, VEL, i)] = trace_state[t, 1, j]
                pstate[ip(d, b, VTRUE, i)] = trace_state[t, 2, j]
                pstate[ip(d, b, PLAST, i)] = trace_state[t, 0, j]
                pstate[ip(d, b, FC, i)] = z
                pstate[ip(d, b, FRC, i)] = z
            act[b * d.NA + n_p] = i
            n_p += 1
        istate[b * N_ISTATE + I_NTP] = n_p
        n_e = istate[b * N_ISTATE + I_NTE]
        for e in range(t_groups[GE + g], t_groups[GE + g + 1]):
            act[b * d.NA + nt + n_e] = e
            n_e += 1
        istate[b * N_ISTATE + I_NTE] = n_e
        n_s = istate[b * N_ISTATE + I_NTS]
        for q in range(t_groups[GC + g], t_groups[GC + g + 1]):
            c = CR + t_groups[CL + q]
            cand[icd(d, b, 2, n_s)] = c
            cell_box(pstate, r_cell, t_cell, boxes, d, b, c, CR)
            n_s += 1
        istate[b * N_ISTATE + I_NTS] = n_s
        if g < MAX_GROUPS:  # (an eager run simulates every group, whatever their number)
            istate[b * N_ISTATE + I_ACTIVE] = istate[b * N_ISTATE + I_ACTIVE] | (1 << g)

    @ti.func
    def part_count(part: ti.template(), n_robot, n_terrain):
        n = n_robot
        if ti.static(part == 1):
            n = n_terrain
        return n

    @ti.func
    def edge_of(part: ti.template(), r_edge: ti.template(), t_edge: ti.template(), r_edgef: ti.template(),
                t_edgef: ti.template(), act: ti.template(), d, b, k, nt, ER):
        """Ends, rest length, stiffness and state slot of the k-th simulated edge of `part`
        (0: robot edge k; 1: the instance's k-th active terrain edge)."""
        ia, ib, e = 0, 0, k
        L0, kk = real(0.0), real(0.0)
        if ti.static(part == 0):
            ia = r_edge[ire(d, b, k, E_A)]
            ib = r_edge[ire(d, b, k, E_B)]
            L0 = r_edgef[iref(d, b, k, 0)]
            kk = r_edgef[iref(d, b, k, 1)]
        else:
            te = act[b * d.NA + nt + k]
            ia = t_edge[te * 2 + 0]
            ib = t_edge[te * 2 + 1]
            L0 = t_edgef[te * 2 + 0]
            kk = t_edgef[te * 2 + 1]
            e = ER + te
        return ia, ib, L0, kk, e

    @ti.func
    def point_of(part: ti.template(), act: ti.template(), d, b, k):
        """Point index of the k-th simulated point of `part` (robot point k, or the k-th
        active terrain point)."""
        i = k
        if ti.static(part == 1):
            i = act[b * d.NA + k]
        return i

    @ti.func
    def cell_features(pstate: ti.template(), r_cell: ti.template(), scratch: ti.template(), d, b, nc):
        """Volume (shoelace area over TR, TL, BL, BR, /0.01 - 1) and mean corner velocity."""
        for c in range(nc):
            q_tl = r_cell[irc(d, b, c, C_CORNER + 0)]
            q_tr = r_cell[irc(d, b, c, C_CORNER + 1)]
            q_br = r_cell[irc(d, b, c, C_CORNER + 2)]
            q_bl = r_cell[irc(d, b, c, C_CORNER + 3)]
            p1 = pstate[ip(d, b, POS, q_tr)]
            p2 = pstate[ip(d, b, POS, q_tl)]
            p3 = pstate[ip(d, b, POS, q_bl)]
            p4 = pstate[ip(d, b, POS, q_br)]
            twice = (p1[0] * p2[1] - p2[0] * p1[1]) + (p2[0] * p3[1] - p3[0] * p2[1]) \
                + (p3[0] * p4[1] - p4[0] * p3[1]) + (p4[0] * p1[1] - p1[0] * p4[1])
            area = real(0.5) * ti.abs(twice)
            v = (pstate[ip(d, b, VEL, q_tl)] + pstate[ip(d, b, VEL, q_tr)] + pstate[ip(d, b, VEL, q_br)]
                 + pstate[ip(d, b, VEL, q_bl)]) / real(4.0)
            scratch[b * d.NS + 3 * c + 0] = area / real(0.01) - real(1.0)
            scratch[b * d.NS + 3 * c + 1] = v[0]
            scratch[b * d.NS + 3 * c + 2] = v[1]

    @ti.func
    def feature(r_cell: ti.template(), scratch: ti.template(), d, b, c, f):
        """Feature f of robot cell c (c < 0: empty or outside the box -> one-hot of empty)."""
        x = real(0.0)
        if c < 0:
            if f == 0:
                x = real(1.0)
        elif f < 5:
            if r_cell[irc(d, b, c, C_TYPE)] == f:
                x = real(1.0)
        else:
            x = scratch[b * d.NS + 3 * c + (f - 5)]
        return x

    @ti.func
    def grid_cell(r_ctrl: ti.template(), d, b, A, W, H, r, c):
        """Robot cell index at body row r, column c, or -1 when empty or outside the body."""
        v = -1
        if r >= 0 and r < H and c >= 0 and c < W:
            v = r_ctrl[b * d.NC + A + r * W + c]
        return v

    @ti.func
    def sigmoid(x):
        return real(1.0) / (real(1.0) + ti.exp(-x))

    @ti.func
    def reset_instance(
        deck_mode, d, b,
        pstate: ti.template(), estate: ti.template(), boxes: ti.template(), istate: ti.template(),
        com_trace: ti.template(), cand: ti.template(), act: ti.template(), r_list: ti.template(),
        r_count: ti.template(), r_edgef: ti.template(), r_cell: ti.template(), r_pos0: ti.template(),
        t_count: ti.template(), t_edgef: ti.template(), t_cell: ti.template(), t_pos0: ti.template(),
        t_groups: ti.template(), t_dyn: ti.template(),
    ):
        """Start state of instance b: robot and terrain at rest, goals at rest lengths. (Part of
        `advance`, not a kernel of its own: every kernel costs its own load time.)"""
        PR = d.PR
        ER = d.ER
        CR = d.CR
        nr = r_count[b * N_RCOUNT + RC_POINTS]
        for i in range(nr):
            pstate[ip(d, b, POS, i)] = r_pos0[b, i]
        for j in range(t_count[TC_POINTS]):
            pstate[ip(d, b, POS, PR + j)] = t_pos0[j]
        for i in range(d.P):
            z = ti.Vector([0.0, 0.0], dt=real)
            pstate[ip(d, b, VEL, i)] = z
            pstate[ip(d, b, VTRUE, i)] = z
            pstate[ip(d, b, FC, i)] = z
            pstate[ip(d, b, FRC, i)] = z
            pstate[ip(d, b, PLAST, i)] = pstate[ip(d, b, POS, i)]
        for e in range(r_count[b * N_RCOUNT + RC_EDGES]):
            estate[ie(d, b, GOAL, e)] = r_edgef[iref(d, b, e, 0)]
            estate[ie(d, b, LEQ, e)] = r_edgef[iref(d, b, e, 0)]
        for e in range(t_count[TC_EDGES]):
            estate[ie(d, b, GOAL, ER + e)] = t_edgef[e * 2 + 0]
            estate[ie(d, b, LEQ, ER + e)] = t_edgef[e * 2 + 0]
        for c in range(t_count[TC_CELLS]):
            cell_box(pstate, r_cell, t_cell, boxes, d, b, CR + c, CR)
        for q in range(r_count[b * N_RCOUNT + RC_SURF]):
            cand[icd(d, b, 1, q)] = r_list[irl(d, b, 0, q)]
        for k in ti.static(range(N_ISTATE)):
            istate[b * N_ISTATE + k] = 0
        # deformable terrain surface cells to test: those of the active groups
        G = t_groups[0]
        if deck_mode != DECK_LAZY:
            for g in range(G):
                activate(pstate, istate, act, cand, boxes, r_cell, t_cell, t_groups, t_dyn,
                         pstate, d, b, g, 0, CR, t_count[TC_DYN_POINTS], False)
        s = ti.Vector([0.0, 0.0], dt=real)
        for i in range(nr):
            s += pstate[ip(d, b, POS, i)]
        com_trace[b, 0] = s / ti.cast(nr, real)

    @ti.kernel
    def advance(
        reset: ti.i32, n_steps: ti.i32, controller: ti.i32, goal_x: real, dims: nd_i,
        n_inputs: ti.i32, Hg: ti.i32, Wg: ti.i32, Hmax: ti.i32, Wmax: ti.i32, record: ti.i32,
        pstate: nd_v, estate: nd_f, boxes: nd_f, istate: nd_i, com_trace: nd_v, cand: nd_i,
        scratch: nd_f, actions: nd_f, weights: nd_f, r_ctrl: nd_i, rec_obs: nd_f, rec_act: nd_f,
        r_count: nd_i, r_edge: nd_i, r_edgef: nd_f, r_cell: nd_i, r_list: nd_i,
        t_count: nd_i, t_edge: nd_i, t_edgef: nd_f, t_cell: nd_i, t_fixed: nd_i,
        t_pos0: nd_v, t_dyn: nd_i, r_pos0: nd_v,
        deck_mode: ti.i32, act: nd_i, t_groups: nd_i, t_group: nd_i, trace_state: nd_v, trace_box: nd_f,
        static_w: real, readback: ti.i32, t_objects: nd_i, obj_state: nd_f,
    ):
        ti.loop_config(block_dim=block_dim)
        for slot in range(dims[D_N] * spread):
            if slot % spread != 0:
                continue
            b = slot // spread
            d = load_dims(dims)
            G = t_groups[0]
            GB = d.NB - G  # rows of `boxes` past the cells: group boxes
            GP, GE, GC, CL = group_offsets(G)
            n_static = t_groups[1]
            n_trigid = t_groups[2]
            SL = CL + t_groups[CL - 1]  # static surface cells, sorted by x
            RL = SL + n_static  # rigid world cells
            margin = real(LAZY_MARGIN)
            PR = d.PR
            ER = d.ER
            CR = d.CR
            T = d.T
            dt = real(DT)
            nr = r_count[b * N_RCOUNT + RC_POINTS]
            ner = r_count[b * N_RCOUNT + RC_EDGES]
            n_surf = r_count[b * N_RCOUNT + RC_SURF]
            n_rigid = r_count[b * N_RCOUNT + RC_RIGID]
            nt = t_count[TC_DYN_POINTS]
            soft_terrain = nt > 0
            if reset != 0:
                reset_instance(deck_mode, d, b, pstate, estate, boxes, istate, com_trace, cand, act,
                               r_list, r_count, r_edgef, r_cell, r_pos0, t_count, t_edgef, t_cell,
                               t_pos0, t_groups, t_dyn)
                if readback != 0:
                    objects_readback(pstate, r_pos0, t_pos0, t_objects, obj_state, d, b, nr)
            for _ in range(n_steps):
                if istate[b * N_ISTATE + I_DONE] != 0:
                    break
                t = istate[b * N_ISTATE + I_T]
                if deck_mode == DECK_LAZY:
                    # take over every group the robot may reach this step (its box over the
                    # step's substeps in the shared run, grown by the static cells touching its
                    # points, is near the robot), or whose cells an active group's cells near
                    lo = pstate[ip(d, b, POS, 0)]
                    hi = lo
                    for i in range(1, nr):
                        lo = ti.min(lo, pstate[ip(d, b, POS, i)])
                        hi = ti.max(hi, pstate[ip(d, b, POS, i)])
                    mask = istate[b * N_ISTATE + I_ACTIVE]
                    for g in range(G):
                        if ((mask >> g) & 1) == 0:
                            rbox = ti.Vector([lo[0], hi[0], lo[1], hi[1]], dt=real)
                            if group_reached(boxes, trace_box, d, b, t, g, mask, GB, G, rbox, 4, margin):
                                activate(pstate, istate, act, cand, boxes, r_cell, t_cell, t_groups,
                                         t_dyn, trace_state, d, b, g, t, CR, nt, True)
                elif deck_mode == DECK_RECORD and t == 0:
                    for j in range(nt):
                        i = t_dyn[j]
                        trace_state[0, 0, j] = pstate[ip(d, b, POS, i)]
                        trace_state[0, 1, j] = pstate[ip(d, b, VEL, i)]
                        trace_state[0, 2, j] = pstate[ip(d, b, VTRUE, i)]
                n_tp = istate[b * N_ISTATE + I_NTP]
                n_te = istate[b * N_ISTATE + I_NTE]
                n_tsurf = istate[b * N_ISTATE + I_NTS]
                # ---- controller: target length multipliers (held for a decision period)
                n_act = r_count[b * N_RCOUNT + RC_ACT]
                A_OFF = 3 * CR + N_HIDDEN
                if controller == CTRL_OPEN_LOOP:
                    for a in range(n_act):
                        scratch[b * d.NS + A_OFF + a] = ti.min(ti.max(actions[b, t, a], real(0.6)), real(1.6))
                elif t % DECISION_PERIOD == 0:
                    k = t // DECISION_PERIOD
                    s_time = real(k % 2)
                    if controller == CTRL_FIXED:
                        for a in range(n_act):
                            scratch[b * d.NS + A_OFF + a] = real(1.0) + (s_time - real(0.4))
                    else:
                        A = d.NC - Hmax * Wmax
                        H = r_count[b * N_RCOUNT + RC_H]
                        W = r_count[b * N_RCOUNT + RC_W]
                        n_in = n_inputs
                        cell_features(pstate, r_cell, scratch, d, b, r_count[b * N_RCOUNT + RC_CELLS])
                        n_units = n_act
                        if controller == CTRL_GLOBAL:
                            n_units = 1  # one hidden layer for the whole body
                        IN_OFF = A_OFF + A
                        for a in range(n_units):
                            c = r_ctrl[b * d.NC + a]
                            row = r_cell[irc(d, b, c, C_ROW)]
                            col = r_cell[irc(d, b, c, C_COL)]
                            for i in range(n_in):  # the observation, once per unit
                                x = s_time
                                if controller == CTRL_MODULAR and i < 9 * N_FEATURES:
                                    m = i // N_FEATURES
                                    x = feature(r_cell, scratch, d, b, grid_cell(
                                        r_ctrl, d, b, A, W, H, row + m // 3 - 1, col + m % 3 - 1), i % N_FEATURES)
                                elif controller == CTRL_GLOBAL and i < N_FEATURES * Hg * Wg:
                                    g = i // N_FEATURES
                                    x = feature(r_cell, scratch, d, b, grid_cell(
                                        r_ctrl, d, b, A, W, H, g // Wg - (Hg - H), g % Wg), i % N_FEATURES)
                                scratch[b * d.NS + IN_OFF + i] = x
                                if record != 0:
                                    rec_obs[b, k, a, i] = x
                            for j in range(N_HIDDEN):
                                h = weights[b * d.NW + n_in * N_HIDDEN + j]
                                acc = real(0.0)
                                for i in range(n_in):
                                    acc += weights[b * d.NW + j * n_in + i] * scratch[b * d.NS + IN_OFF + i]
                                scratch[b * d.NS + 3 * CR + j] = ti.max(h + acc, real(0.0))
                            if controller == CTRL_MODULAR:
                                w2 = n_in * N_HIDDEN + N_HIDDEN
                                out = weights[b * d.NW + w2 + N_HIDDEN]
                                acc = real(0.0)
                                for j in range(N_HIDDEN):
                                    acc += weights[b * d.NW + w2 + j] * scratch[b * d.NS + 3 * CR + j]
                                mult = real(1.0) + (sigmoid(out + acc) - real(0.4))
                                scratch[b * d.NS + A_OFF + a] = ti.min(ti.max(mult, real(0.6)), real(1.6))
                        if controller == CTRL_GLOBAL:
                            n_out = Hg * Wg
                            w2 = n_in * N_HIDDEN + N_HIDDEN
                            for a in range(n_act):
                                c = r_ctrl[b * d.NC + a]
                                o = (r_cell[irc(d, b, c, C_ROW)] + (Hg - H)) * Wg + r_cell[irc(d, b, c, C_COL)]
                                out = weights[b * d.NW + w2 + n_out * N_HIDDEN + o]
                                acc = real(0.0)
                                for j in range(N_HIDDEN):
                                    acc += weights[b * d.NW + w2 + o * N_HIDDEN + j] * scratch[b * d.NS + 3 * CR + j]
                                mult = real(1.0) + (sigmoid(out + acc) - real(0.4))
                                scratch[b * d.NS + A_OFF + a] = ti.min(ti.max(mult, real(0.6)), real(1.6))
                    if record != 0:
                        for a in range(n_act):
                            rec_act[b, k, a] = scratch[b * d.NS + A_OFF + a]
                # ---- multipliers -> goals of the driven sides (mean over the sharing actuators)
                for e in range(ner):
                    d0 = r_edge[ire(d, b, e, E_DRV0)]
                    if d0 >= 0:
                        d1 = r_edge[ire(d, b, e, E_DRV1)]
                        total = scratch[b * d.NS + A_OFF + d0]
                        cnt = 1
                        if d1 >= 0:
                            total = total + scratch[b * d.NS + A_OFF + d1]
                            cnt = 2
                        estate[ie(d, b, GOAL, e)] = total * (r_edgef[iref(d, b, e, 0)] / real(cnt))
                unstable = False
                for _sub in range(SUBSTEPS):
                    # ---- 1. contact forces from current positions and vel_true (FC was
                    # zeroed by the previous substep's last pass, or by reset)
                    lo = ti.Vector([1e30, 1e30], dt=real)
                    hi = ti.Vector([-1e30, -1e30], dt=real)
                    for q in range(n_surf):
                        c = r_list[irl(d, b, 0, q)]
                        cell_box(pstate, r_cell, t_cell, boxes, d, b, c, CR)
                        lo[0] = ti.min(lo[0], boxes[ibx(d, b, c, 0)])
                        hi[0] = ti.max(hi[0], boxes[ibx(d, b, c, 1)])
                        lo[1] = ti.min(lo[1], boxes[ibx(d, b, c, 2)])
                        hi[1] = ti.max(hi[1], boxes[ibx(d, b, c, 3)])
                    rbox = ti.Vector([lo[0], hi[0], lo[1], hi[1]], dt=real)
                    if soft_terrain:  # boxes of the active groups' cells (static ones never change)
                        mask = istate[b * N_ISTATE + I_ACTIVE]
                        for g in range(G):
                            if deck_mode == DECK_EAGER or ((mask >> g) & 1) != 0:
                                glo = ti.Vector([1e30, 1e30], dt=real)
                                ghi = ti.Vector([-1e30, -1e30], dt=real)
                                for q in range(t_groups[GC + g], t_groups[GC + g + 1]):
                                    c = CR + t_groups[CL + q]
                                    cell_box(pstate, r_cell, t_cell, boxes, d, b, c, CR)
                                    glo[0] = ti.min(glo[0], boxes[ibx(d, b, c, 0)])
                                    ghi[0] = ti.max(ghi[0], boxes[ibx(d, b, c, 1)])
                                    glo[1] = ti.min(glo[1], boxes[ibx(d, b, c, 2)])
                                    ghi[1] = ti.max(ghi[1], boxes[ibx(d, b, c, 3)])
                                if deck_mode == DECK_RECORD:
                                    trace_box[itb(d, t, g, 0)] = ti.min(trace_box[itb(d, t, g, 0)], glo[0])
                                    trace_box[itb(d, t, g, 1)] = ti.max(trace_box[itb(d, t, g, 1)], ghi[0])
                                    trace_box[itb(d, t, g, 2)] = ti.min(trace_box[itb(d, t, g, 2)], glo[1])
                                    trace_box[itb(d, t, g, 3)] = ti.max(trace_box[itb(d, t, g, 3)], ghi[1])
                                else:
                                    boxes[ibx(d, b, GB + g, 0)] = glo[0]
                                    boxes[ibx(d, b, GB + g, 1)] = ghi[0]
                                    boxes[ibx(d, b, GB + g, 2)] = glo[1]
                                    boxes[ibx(d, b, GB + g, 3)] = ghi[1]
                        if deck_mode == DECK_LAZY:
                            # nothing may reach a group left on the shared trajectory: its cells
                            # are not in this instance's lists
                            for g in range(G):
                                if ((mask >> g) & 1) == 0:
                                    if group_reached(boxes, trace_box, d, b, t, g, mask, GB, G, rbox, 0,
                                                     real(0.0)):
                                        istate[b * N_ISTATE + I_VIOL] = 1
                    # robot vs terrain candidates: the static cells whose box can overlap the
                    # robot's (binary search in their x order), then the active group cells
                    n_cand = 0
                    q0 = first_static(boxes, t_groups, d, b, SL, n_static, CR, lo[0] - static_w)
                    for q in range(q0, n_static):
                        c = CR + t_groups[SL + q]
                        w = load_box(boxes, d, b, c)
                        if w[0] > hi[0]:
                            break
                        if boxes_meet(rbox, w):
                            cand[icd(d, b, 0, n_cand)] = c
                            n_cand += 1
                    for q in range(n_tsurf):
                        c = cand[icd(d, b, 2, q)]
                        if boxes_meet(rbox, load_box(boxes, d, b, c)):
                            cand[icd(d, b, 0, n_cand)] = c
                            n_cand += 1
                    # sweep orders: surface cells sorted by their box's left edge (insertion sort,
                    # nearly sorted from the previous substep). Terrain ties go by cell index, so
                    # the order of any subset of terrain cells is a function of their boxes alone
                    # (the lazy deck's active lists then see the eager run's order).
                    for side in range(2):
                        n_sort = n_surf
                        if side == 1:
                            n_sort = n_tsurf
                        for q in range(1, n_sort):
                            key = cand[icd(d, b, 1 + side, q)]
                            x = boxes[ibx(d, b, key, 0)]
                            j = q - 1
                            while j >= 0:
                                prev = cand[icd(d, b, 1 + side, j)]
                                xp = boxes[ibx(d, b, prev, 0)]
                                if not (xp > x or (side == 1 and xp == x and prev > key)):
                                    break
                                cand[icd(d, b, 1 + side, j + 1)] = prev
                                j -= 1
                            cand[icd(d, b, 1 + side, j + 1)] = key
                    # Cell pairs, in four phases: 0 robot self-contact (sweep; doubled, and
                    # counted for the instability rule), 1 robot vs terrain candidates (single
                    # weight), 2 movable world cells among themselves (sweep), 3 movable world
                    # cells vs static ones; in phases 2 and 3 a pair within one simulated object
                    # is self-contact (doubled), a pair of two objects is visited once (spec
                    # section 4). Pairs of two static cells are skipped: they only push fixed
                    # points, which never move. One loop for all phases keeps a single inlined
                    # copy of the contact resolution (each copy adds ~3 s of compile time).
                    close_pairs = 0
                    for phase in range(4):
                        n_outer = n_surf
                        factor = real(2.0)
                        if phase == 1:
                            factor = real(1.0)
                        elif phase >= 2:
                            n_outer = n_tsurf
                        for q1 in range(n_outer):
                            c1 = 0
                            lo2 = q1 + 1
                            hi2 = n_surf
                            if phase == 0:
                                c1 = cand[icd(d, b, 1, q1)]
                            elif phase == 1:
                                c1 = r_list[irl(d, b, 0, q1)]
                                lo2 = 0
                                hi2 = n_cand
                            else:
                                c1 = cand[icd(d, b, 2, q1)]
                                hi2 = n_tsurf
                            u = load_box(boxes, d, b, c1)
                            k1 = cell_corners(r_cell, t_cell, d, b, c1, CR)
                            if phase == 3:
                                lo2 = first_static(boxes, t_groups, d, b, SL, n_static, CR, u[0] - static_w)
                                hi2 = n_static
                            for q2 in range(lo2, hi2):
                                c2 = 0
                                if phase == 0:
                                    c2 = cand[icd(d, b, 1, q2)]
                                elif phase == 1:
                                    c2 = cand[icd(d, b, 0, q2)]
                                elif phase == 2:
                                    c2 = cand[icd(d, b, 2, q2)]
                                else:
                                    c2 = CR + t_groups[SL + q2]
                                w = load_box(boxes, d, b, c2)
                                if phase != 1 and w[0] > u[1]:
                                    break  # sorted by left edge: no later cell overlaps c1 in x
                                if boxes_meet(u, w):
                                    if phase == 0:
                                        r1, r2 = irc(d, b, c1, 0), irc(d, b, c2, 0)
                                        dr = ti.abs(r_cell[r1 + C_ROW] - r_cell[r2 + C_ROW])
                                        dc = ti.abs(r_cell[r1 + C_COL] - r_cell[r2 + C_COL])
                                        if dr > 1 or dc > 1:
                                            close_pairs += 1
                                    k2 = cell_corners(r_cell, t_cell, d, b, c2, CR)
                                    weight = factor
                                    if phase >= 2 and (t_cell[(c1 - CR) * N_CELL_COLS + C_OBJECT]
                                                       != t_cell[(c2 - CR) * N_CELL_COLS + C_OBJECT]):
                                        weight = real(1.0)  # two world objects: one visit, not a self-pair
                                    contact_pair(pstate, r_cell, t_cell, istate, t_group, deck_mode, d, b, CR, PR,
                                                 c1, c2, k1, k2, u, w, weight)
                    # ---- 2.+3. RK4 with frozen FC and rest lengths. The rest lengths are re-based
                    # on the current lengths during the first stage (whose state is the current
                    # one). The stage state lives in POS/VEL; FRC accumulates spring forces and is
                    # zeroed as it is consumed.
                    for stage in range(4):  # a runtime loop: unrolled, it costs ~0.5 s of every kernel load
                        weight = real(2.0)
                        if stage == 0 or stage == 3:
                            weight = real(1.0)
                        step_frac = real(0.5)
                        if stage == 2:
                            step_frac = real(1.0)
                        for part in ti.static(PARTS):
                            for k in range(part_count(part, ner, n_te)):
                                ia, ib, L0, kk, e = edge_of(part, r_edge, t_edge, r_edgef, t_edgef, act,
                                                            d, b, k, nt, ER)
                                dv = pstate[ip(d, b, POS, ia)] - pstate[ip(d, b, POS, ib)]
                                L = length(dv)
                                leq = real(0.0)
                                if stage == 0:
                                    leq = L + real(REBASE) * (estate[ie(d, b, GOAL, e)] - L)
                                    estate[ie(d, b, LEQ, e)] = leq
                                else:
                                    leq = estate[ie(d, b, LEQ, e)]
                                sd = (kk * (L - leq) / L) * dv
                                pstate[ip(d, b, FRC, ia)] = pstate[ip(d, b, FRC, ia)] - sd
                                pstate[ip(d, b, FRC, ib)] = pstate[ip(d, b, FRC, ib)] + sd
                        for part in ti.static(PARTS):
                            for k in range(part_count(part, nr, n_tp)):
                                i = point_of(part, act, d, b, k)
                                ps = pstate[ip(d, b, POS, i)]
                                vs = pstate[ip(d, b, VEL, i)]
                                if stage == 0:
                                    pstate[ip(d, b, P0, i)] = ps
                                    pstate[ip(d, b, V0, i)] = vs
                                f = pstate[ip(d, b, FRC, i)] - real(DRAG) * vs
                                pstate[ip(d, b, FRC, i)] = ti.Vector([0.0, 0.0], dt=real)
                                f[1] -= real(GRAVITY)
                                f += pstate[ip(d, b, FC, i)]
                                if ps[1] < 0:
                                    nf = -real(GROUND_K) * ps[1]
                                    f[1] += nf
                                    f[0] += -real(2.0) * nf * ti.cast(ti.tanh(real(0.2) * nf * vs[0]), real)
                                kp = dt * vs
                                kv = dt * f
                                if stage == 0:
                                    pstate[ip(d, b, DP, i)] = kp
                                    pstate[ip(d, b, DV, i)] = kv
                                elif stage < 3:
                                    pstate[ip(d, b, DP, i)] = pstate[ip(d, b, DP, i)] + weight * kp
                                    pstate[ip(d, b, DV, i)] = pstate[ip(d, b, DV, i)] + weight * kv
                                if stage < 3:
                                    pstate[ip(d, b, POS, i)] = pstate[ip(d, b, P0, i)] + kp * step_frac
                                    pstate[ip(d, b, VEL, i)] = pstate[ip(d, b, V0, i)] + kv * step_frac
                                elif ti.static(part == 1) and is_fixed(t_fixed, i, PR):
                                    # fixed points drop their increment
                                    pstate[ip(d, b, POS, i)] = pstate[ip(d, b, P0, i)]
                                    pstate[ip(d, b, VEL, i)] = pstate[ip(d, b, V0, i)]
                                else:
                                    pstate[ip(d, b, POS, i)] = (pstate[ip(d, b, P0, i)]
                                                                + (pstate[ip(d, b, DP, i)] + kp) / real(6.0))
                                    pstate[ip(d, b, VEL, i)] = (pstate[ip(d, b, V0, i)]
                                                                + (pstate[ip(d, b, DV, i)] + kv) / real(6.0))
                    # ---- 4. edge-length projection: Jacobi pass on all edges (into FRC) ...
                    n_corr = 0
                    for part in ti.static(PARTS):
                        for k in range(part_count(part, ner, n_te)):
                            ia, ib, L0, kk, e = edge_of(part, r_edge, t_edge, r_edgef, t_edgef, act,
                                                        d, b, k, nt, ER)
                            dv = pstate[ip(d, b, POS, ia)] - pstate[ip(d, b, POS, ib)]
                            L2 = dv.dot(dv)
                            lim = real(0.0)
                            # clearly inside the band (squared lengths, with margin): no correction,
                            # so the square root is only taken near or outside the band
                            if not (L2 > real(0.5625 * (1 + 1e-9)) * L0 * L0
                                    and L2 < real(1.5625 * (1 - 1e-9)) * L0 * L0):
                                rho = length(dv) / L0
                                if rho > real(1.25):
                                    lim = real(1.25)
                                elif rho < real(0.75):
                                    lim = real(0.75)
                            if lim != 0:
                                n_corr += 1
                                L = length(dv)
                                c = dv * (L - lim * L0) / (real(2.0) * L)
                                if ti.static(part == 0) or not is_fixed(t_fixed, ia, PR):
                                    pstate[ip(d, b, FRC, ia)] = pstate[ip(d, b, FRC, ia)] - (real(0.8) * c)
                                if ti.static(part == 0) or not is_fixed(t_fixed, ib, PR):
                                    pstate[ip(d, b, FRC, ib)] = pstate[ip(d, b, FRC, ib)] + (real(0.8) * c)
                    if n_corr > 0:  # (FRC is zero everywhere otherwise)
                        for part in ti.static(PARTS):
                            for k in range(part_count(part, nr, n_tp)):
                                i = point_of(part, act, d, b, k)
                                pstate[ip(d, b, POS, i)] = pstate[ip(d, b, POS, i)] + pstate[ip(d, b, FRC, i)]
                                pstate[ip(d, b, FRC, i)] = ti.Vector([0.0, 0.0], dt=real)
                    # ... then Gauss-Seidel on rigid cells' sides: the robot's, then the world's
                    # (those of groups this instance simulates; two groups share no point, so
                    # skipping one does not change the others)
                    for q in range(n_rigid):
                        c = r_list[irl(d, b, 1, q)]
                        for s in ti.static(range(4)):
                            e = r_cell[irc(d, b, c, C_SIDE_EDGE + s)]
                            rigid_side_projection(pstate, d, b, r_edge[ire(d, b, e, E_A)],
                                                  r_edge[ire(d, b, e, E_B)], r_edgef[iref(d, b, e, 0)])
                    active_mask = istate[b * N_ISTATE + I_ACTIVE]
                    for q in range(n_trigid):
                        tc = t_groups[RL + q]
                        g = t_cell[tc * N_CELL_COLS + C_GROUP]
                        if deck_mode == DECK_EAGER or ((active_mask >> g) & 1) != 0:
                            for s in ti.static(range(4)):
                                te = t_cell[tc * N_CELL_COLS + C_SIDE_EDGE + s]
                                rigid_side_projection(pstate, d, b, t_edge[te * 2 + 0], t_edge[te * 2 + 1],
                                                      t_edgef[te * 2 + 0])
                    # ---- 5. finite-difference velocity for the next contacts
                    for part in ti.static(PARTS):
                        for k in range(part_count(part, nr, n_tp)):
                            i = point_of(part, act, d, b, k)
                            pos = pstate[ip(d, b, POS, i)]
                            pstate[ip(d, b, VTRUE, i)] = (pos - pstate[ip(d, b, PLAST, i)]) / dt
                            pstate[ip(d, b, PLAST, i)] = pos
                            pstate[ip(d, b, FC, i)] = ti.Vector([0.0, 0.0], dt=real)
                    # ---- 6. instability: too many overlapping non-neighbour surface pairs
                    if 2 * close_pairs > n_surf:
                        unstable = True
                        break
                    if deck_mode == DECK_LAZY and istate[b * N_ISTATE + I_VIOL] != 0:
                        break
                if deck_mode == DECK_LAZY and istate[b * N_ISTATE + I_VIOL] != 0:
                    istate[b * N_ISTATE + I_DONE] = 1  # this instance is re-run with every group simulated
                    break
                if deck_mode == DECK_RECORD:
                    for j in range(nt):
                        i = t_dyn[j]
                        trace_state[t + 1, 0, j] = pstate[ip(d, b, POS, i)]
                        trace_state[t + 1, 1, j] = pstate[ip(d, b, VEL, i)]
                        trace_state[t + 1, 2, j] = pstate[ip(d, b, VTRUE, i)]
                if unstable:
                    istate[b * N_ISTATE + I_UNSTABLE] = 1
                    istate[b * N_ISTATE + I_DONE] = 1
                    istate[b * N_ISTATE + I_T] = t + 1
                    com_trace[b, t + 1] = com_trace[b, t]
                    break
                s = ti.Vector([0.0, 0.0], dt=real)
                for i in range(nr):
                    s += pstate[ip(d, b, POS, i)]
                com = s / ti.cast(nr, real)
                istate[b * N_ISTATE + I_T] = t + 1
                com_trace[b, t + 1] = com
                if readback != 0:
                    objects_readback(pstate, r_pos0, t_pos0, t_objects, obj_state, d, b, nr)
                if com[0] > goal_x:
                    istate[b * N_ISTATE + I_GOAL] = 1
                    istate[b * N_ISTATE + I_DONE] = 1
                elif t + 1 >= T:
                    istate[b * N_ISTATE + I_DONE] = 1

    return advance
