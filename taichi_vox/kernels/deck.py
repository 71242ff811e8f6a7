"""The lazy deck: movable world groups no robot is near follow one shared trajectory.

A world's movable points fall into groups -- connected components through springs, e.g. the
bridge's spans between two pillars, or a package -- that interact only by contact. A group
that no robot is near evolves the same way in every instance, so it is recorded once per
process (``DECK.record``, a probe robot far away) and an instance takes it over (copying its
recorded state) only from the env step its robot comes within `LAZY_MARGIN` of the group's
recorded box. This is exact, not an approximation: when the assumption fails (something
reaches an unowned group's cells within a step, or a contact pushes one of its points) the
kernel flags the instance (``INSTANCE.violated``) and the host re-runs it with every group
simulated.
"""
from types import SimpleNamespace

import taichi as ti

from .layout import (BOX, CANDIDATES, CELL, DECK, INSTANCE, LAZY_MARGIN, MAX_GROUPS, POINT, WORLD_COUNT,
                     group_table_offsets)


def build_deck(real, ix, geo, cl):
    group_offsets = ti.func(group_table_offsets)  # the same table layout, in Taichi scope

    @ti.func
    def group_simulated(instance_state: ti.template(), d: ti.template(), b, g):
        """Whether instance b simulates world group g (every group, unless lazy)."""
        active = True
        if d.deck_mode != DECK.eager:
            active = ((instance_state[ix.instance(b, INSTANCE.active_groups)] >> g) & 1) != 0
        return active

    @ti.func
    def check_contact(robot_ints: ti.template(), world_ints: ti.template(), instance_state: ti.template(),
                      d: ti.template(), b, m, r, p, pa, pb):
        """Lazy deck: a contact pushing a point of a group left on the shared trajectory breaks
        that trajectory. Recording: a contact whose points span two groups couples them."""
        if d.deck_mode == DECK.lazy:
            active = instance_state[ix.instance(b, INSTANCE.active_groups)]
            for x in ti.static(range(3)):
                i = p
                if x == 1:
                    i = pa
                elif x == 2:
                    i = pb
                g = cl.point_group(world_ints, d, i)
                if g >= 0 and ((active >> g) & 1) == 0:
                    instance_state[ix.instance(b, INSTANCE.violated)] = 1
        elif d.deck_mode == DECK.record:
            g0 = -1
            for x in ti.static(range(5)):
                g = -1
                if ti.static(x == 0):
                    g = cl.point_group(world_ints, d, p)
                elif ti.static(x == 1):
                    g = cl.point_group(world_ints, d, pa)
                elif ti.static(x == 2):
                    g = cl.point_group(world_ints, d, pb)
                elif ti.static(x == 3):
                    g = cl.cell_col(robot_ints, world_ints, d, b, m, CELL.group)
                else:
                    g = cl.cell_col(robot_ints, world_ints, d, b, r, CELL.group)
                if g >= 0:
                    if g0 < 0:
                        g0 = g
                    elif g != g0:
                        instance_state[ix.instance(b, INSTANCE.violated)] = 1

    @ti.func
    def recorded_box(trace_box: ti.template(), d: ti.template(), t, g, col):
        return ti.Vector([trace_box[ix.trace_box_at(d, t, g, col + k)] for k in ti.static(range(4))], dt=real)

    @ti.func
    def group_reached(boxes: ti.template(), trace_box: ti.template(), d: ti.template(), b, t, g, mask, group_box_row,
                      n_groups, robot_box, robot_col, grow):
        """Whether the robot's box (x0, x1, y0, y1) meets group g's recorded box for step t
        (columns robot_col..+3 of trace_box), or an active group's cells' box meets g's cells'
        box (columns 0..3), both recorded boxes grown by `grow`."""
        widen = ti.Vector([-grow, grow, -grow, grow], dt=real)
        reached = geo.boxes_meet(robot_box, recorded_box(trace_box, d, t, g, robot_col) + widen)
        for h in range(n_groups):
            if ((mask >> h) & 1) != 0:
                reached = reached or geo.boxes_meet(cl.load_box(boxes, d, b, group_box_row + h),
                                                    recorded_box(trace_box, d, t, g, 0) + widen)
        return reached

    @ti.func
    def activate(point_state: ti.template(), instance_state: ti.template(), world_lists: ti.template(),
                 candidates: ti.template(), boxes: ti.template(), robot_ints: ti.template(),
                 world_ints: ti.template(), trace_state: ti.template(), d: ti.template(), b, g, t, copy: ti.template()):
        """Start simulating world group g in instance b: append its points, edges and surface
        cells to the instance's lists; with `copy`, take its state at env step t from the
        shared trajectory (which it has followed exactly so far)."""
        G = world_ints[d.world_table_groups]
        GP, GE, GC, CL = group_offsets(G)
        groups = d.world_table_groups
        n_dynamic = world_ints[d.world_table_count + WORLD_COUNT.dynamic_points]
        n_p = instance_state[ix.instance(b, INSTANCE.n_world_points)]
        for j in range(world_ints[groups + GP + g], world_ints[groups + GP + g + 1]):
            i = world_ints[d.world_table_dynamic + j]
            if ti.static(copy):
                z = ti.Vector([0.0, 0.0], dt=real)
                point_state[ix.point(d, b, POINT.pos, i)] = trace_state[t, 0, j]
                point_state[ix.point(d, b, POINT.vel, i)] = trace_state[t, 1, j]
                point_state[ix.point(d, b, POINT.vel_true, i)] = trace_state[t, 2, j]
                point_state[ix.point(d, b, POINT.pos_last, i)] = trace_state[t, 0, j]
                point_state[ix.point(d, b, POINT.contact_force, i)] = z
                point_state[ix.point(d, b, POINT.force, i)] = z
            world_lists[ix.world_list(d, b, n_p)] = i
            n_p += 1
        instance_state[ix.instance(b, INSTANCE.n_world_points)] = n_p
        n_e = instance_state[ix.instance(b, INSTANCE.n_world_edges)]
        for e in range(world_ints[groups + GE + g], world_ints[groups + GE + g + 1]):
            world_lists[ix.world_list(d, b, n_dynamic + n_e)] = e
            n_e += 1
        instance_state[ix.instance(b, INSTANCE.n_world_edges)] = n_e
        n_s = instance_state[ix.instance(b, INSTANCE.n_world_surface)]
        for q in range(world_ints[groups + GC + g], world_ints[groups + GC + g + 1]):
            c = d.robot_cells + world_ints[groups + CL + q]
            candidates[ix.candidate(d, b, CANDIDATES.world_sweep, n_s)] = c
            cl.update_cell_box(point_state, robot_ints, world_ints, boxes, d, b, c)
            n_s += 1
        instance_state[ix.instance(b, INSTANCE.n_world_surface)] = n_s
        if g < MAX_GROUPS:  # (an eager run simulates every group, whatever their number)
            mask = instance_state[ix.instance(b, INSTANCE.active_groups)]
            instance_state[ix.instance(b, INSTANCE.active_groups)] = mask | (1 << g)

    @ti.func
    def activate_all(point_state: ti.template(), instance_state: ti.template(), world_lists: ti.template(),
                     candidates: ti.template(), boxes: ti.template(), robot_ints: ti.template(),
                     world_ints: ti.template(), d: ti.template(), b):
        """At reset, unless lazy: every group is simulated from its start state."""
        if d.deck_mode != DECK.lazy:
            for g in range(world_ints[d.world_table_groups]):
                activate(point_state, instance_state, world_lists, candidates, boxes, robot_ints, world_ints,
                         point_state, d, b, g, 0, False)

    @ti.func
    def robot_bounds(point_state: ti.template(), d: ti.template(), b, n_robot):
        lo = cl.position(point_state, d, b, 0)
        hi = lo
        for i in range(1, n_robot):
            lo = ti.min(lo, cl.position(point_state, d, b, i))
            hi = ti.max(hi, cl.position(point_state, d, b, i))
        return ti.Vector([lo[0], hi[0], lo[1], hi[1]], dt=real)

    @ti.func
    def take_over_reached_groups(point_state: ti.template(), instance_state: ti.template(),
                                 world_lists: ti.template(), candidates: ti.template(), boxes: ti.template(),
                                 robot_ints: ti.template(), world_ints: ti.template(), trace_state: ti.template(),
                                 trace_box: ti.template(), d: ti.template(), b, t, n_robot):
        """Lazy: take over every group the robot may reach during env step t (its recorded box
        over the step's substeps, grown by the static cells touching its points, is near the
        robot), or whose cells an active group's cells near."""
        G = world_ints[d.world_table_groups]
        robot_box = robot_bounds(point_state, d, b, n_robot)
        mask = instance_state[ix.instance(b, INSTANCE.active_groups)]
        for g in range(G):
            if ((mask >> g) & 1) == 0:
                if group_reached(boxes, trace_box, d, b, t, g, mask, d.box_rows - G, G, robot_box, 4,
                                 real(LAZY_MARGIN)):
                    activate(point_state, instance_state, world_lists, candidates, boxes, robot_ints,
                             world_ints, trace_state, d, b, g, t, True)

    @ti.func
    def record_state(point_state: ti.template(), world_ints: ti.template(), trace_state: ti.template(),
                     d: ti.template(), b, t):
        """Recording: the dynamic world points' state after env step t."""
        for j in range(world_ints[d.world_table_count + WORLD_COUNT.dynamic_points]):
            i = world_ints[d.world_table_dynamic + j]
            trace_state[t, 0, j] = point_state[ix.point(d, b, POINT.pos, i)]
            trace_state[t, 1, j] = point_state[ix.point(d, b, POINT.vel, i)]
            trace_state[t, 2, j] = point_state[ix.point(d, b, POINT.vel_true, i)]

    @ti.func
    def sync_untouched_groups(point_state: ti.template(), instance_state: ti.template(), world_ints: ti.template(),
                              trace_state: ti.template(), d: ti.template(), b, t):
        """Lazy, with read-back: the points of the groups this instance leaves on the shared
        trajectory take its state after env step t, so that whatever reads the instance's points
        (read-back, observations, the host) sees the world an eager run has. A copy per env step
        of the untouched points, in place of simulating them every substep."""
        G = world_ints[d.world_table_groups]
        GP, GE, GC, CL = group_offsets(G)
        groups = d.world_table_groups
        mask = instance_state[ix.instance(b, INSTANCE.active_groups)]
        for g in range(G):
            if ((mask >> g) & 1) == 0:
                for j in range(world_ints[groups + GP + g], world_ints[groups + GP + g + 1]):
                    i = world_ints[d.world_table_dynamic + j]
                    point_state[ix.point(d, b, POINT.pos, i)] = trace_state[t, 0, j]
                    point_state[ix.point(d, b, POINT.vel, i)] = trace_state[t, 1, j]
                    point_state[ix.point(d, b, POINT.vel_true, i)] = trace_state[t, 2, j]

    @ti.func
    def update_group_boxes(point_state: ti.template(), instance_state: ti.template(), robot_ints: ti.template(),
                           world_ints: ti.template(), boxes: ti.template(), trace_box: ti.template(), d: ti.template(),
                           b, t, robot_box):
        """Boxes of the simulated groups' surface cells and of each group (static cells never
        change); recording, the union of a group's boxes over the step; lazy, the check that
        nothing reached a group left on the shared trajectory (its cells are not in this
        instance's lists)."""
        G = world_ints[d.world_table_groups]
        GP, GE, GC, CL = group_offsets(G)
        groups = d.world_table_groups
        group_box_row = d.box_rows - G
        mask = instance_state[ix.instance(b, INSTANCE.active_groups)]
        for g in range(G):
            if d.deck_mode == DECK.eager or ((mask >> g) & 1) != 0:
                glo = ti.Vector([1e30, 1e30], dt=real)
                ghi = ti.Vector([-1e30, -1e30], dt=real)
                for q in range(world_ints[groups + GC + g], world_ints[groups + GC + g + 1]):
                    c = d.robot_cells + world_ints[groups + CL + q]
                    cl.update_cell_box(point_state, robot_ints, world_ints, boxes, d, b, c)
                    glo[0] = ti.min(glo[0], boxes[ix.box(d, b, c, BOX.x0)])
                    ghi[0] = ti.max(ghi[0], boxes[ix.box(d, b, c, BOX.x1)])
                    glo[1] = ti.min(glo[1], boxes[ix.box(d, b, c, BOX.y0)])
                    ghi[1] = ti.max(ghi[1], boxes[ix.box(d, b, c, BOX.y1)])
                if d.deck_mode == DECK.record:
                    tb = ix.trace_box_at(d, t, g, 0)
                    trace_box[tb + 0] = ti.min(trace_box[tb + 0], glo[0])
                    trace_box[tb + 1] = ti.max(trace_box[tb + 1], ghi[0])
                    trace_box[tb + 2] = ti.min(trace_box[tb + 2], glo[1])
                    trace_box[tb + 3] = ti.max(trace_box[tb + 3], ghi[1])
                else:
                    boxes[ix.box(d, b, group_box_row + g, BOX.x0)] = glo[0]
                    boxes[ix.box(d, b, group_box_row + g, BOX.x1)] = ghi[0]
                    boxes[ix.box(d, b, group_box_row + g, BOX.y0)] = glo[1]
                    boxes[ix.box(d, b, group_box_row + g, BOX.y1)] = ghi[1]
        if d.deck_mode == DECK.lazy:
            for g in range(G):
                if ((mask >> g) & 1) == 0:
                    if group_reached(boxes, trace_box, d, b, t, g, mask, group_box_row, G, robot_box, 0, real(0.0)):
                        instance_state[ix.instance(b, INSTANCE.violated)] = 1

    return SimpleNamespace(group_simulated=group_simulated, check_contact=check_contact, activate=activate,
                           activate_all=activate_all, take_over_reached_groups=take_over_reached_groups,
                           record_state=record_state, sync_untouched_groups=sync_untouched_groups,
                           update_group_boxes=update_group_boxes)
