"""A task's observation, written in the kernel at the end of a stepping call (`layout.OBS`).

The task table (``task_ints`` from ``obs_parts``: the number of parts, then one `layout.OBS_PART`
record per part) lists the parts in the task's order; they are written one after the other
into the instance's row of ``step_out`` (the robot's 2n relative positions take 2n entries of
its own body, so a smaller body's later parts move forward) and the rest of the row is zeroed:
exactly the packed, padded layout of the gymnasium environments. Everything but the points
comes from the read-back (COMs, velocities, orientations: `readback`); the relative positions
and the floor and ceiling sensors read the points. On an unstable step EvoGym keeps its last
snapshot, so the parts that read points are left as the previous call wrote them (from that
same snapshot) while the read-back, which was not updated, gives the rest.

Sensors follow EvoGym's ``get_floor_obs`` / ``get_ceil_obs`` in voxel units: every position is
divided by the voxel size first, as EvoGym does, through `readback.rounded`-style opaque values
so that Taichi's fast math can neither turn the divisions into multiplications nor reassociate
the column edges' sums (a terrain point sits on a column's edge to rounding whenever the robot
is symmetric about its COM: `to_voxels`, `sensor`).
"""
from types import SimpleNamespace

import taichi as ti

from .layout import INSTANCE, OBS, OBS_PART, READBACK, READBACK_TIME

SIGHT_RANGE = 5.0  # voxels (EvoGym's default sight_range)


def build_observations(real, ix, cl, voxel_size: float):
    int_t = ti.i64 if real == ti.f64 else ti.i32

    @ti.func
    def opaque(v, d: ti.template(), k: ti.template()):
        """v, a value the compiler cannot see through (see `readback.rounded`); each k a
        different-looking one, so that no two divisions share a divisor."""
        return ti.bit_cast(ti.bit_cast(v, int_t) ^ (ti.cast(d.zero, int_t) * k), real)

    @ti.func
    def to_voxels(p, d: ti.template()):
        """p / voxel size, component by component, as true divisions: LLVM turns two divisions by
        one value into a reciprocal and two products (1.25 / 0.1 -> 2.5000000000000004), which
        moves a robot centred on a voxel edge across it."""
        return ti.Vector([p[0] / opaque(real(voxel_size), d, 1), p[1] / opaque(real(voxel_size), d, 2)], dt=real)

    @ti.func
    def read(readback: ti.template(), d: ti.template(), b, n_objects, o, f):
        return readback[ix.readback_at(d, b, n_objects, READBACK_TIME.after, o, f)]

    @ti.func
    def put(step_out: ti.template(), d: ti.template(), b, k, v):
        step_out[ix.step_out_at(d, b, k)] = v

    @ti.func
    def sensor(point_state: ti.template(), world_ints: ti.template(), step_out: ti.template(), d: ti.template(), b,
               n_robot, k, below, sight_dist, mask):
        """EvoGym's floor (below) or ceiling distances in 2 sight_dist + 1 voxel columns around the
        robot's COM, from the points of the world objects in `mask`, into step_out from k."""
        c = ti.Vector([0.0, 0.0], dt=real)
        for i in range(n_robot):  # summed in point order, as numpy's mean of EvoGym's (2, n) array is
            s = c + to_voxels(cl.position(point_state, d, b, i), d)
            c = ti.Vector([opaque(s[0], d, 13), opaque(s[1], d, 14)], dt=real)
        n = ti.cast(n_robot, real)
        c = ti.Vector([c[0] / opaque(n, d, 3), c[1] / opaque(n, d, 4)], dt=real)  # (two true divisions, too)
        n_objects = world_ints[d.world_table_objects]
        reach = ti.cast(sight_dist, real) + real(0.5)
        view_lo = opaque(c[0] - opaque(reach, d, 5), d, 6)  # each sum as written (no reassociation)
        view_hi = opaque(c[0] + opaque(reach, d, 7), d, 8)
        for col in range(2 * sight_dist + 1):
            off = ti.cast(col - sight_dist, real)
            col_lo = opaque(c[0] + opaque(off - real(0.5), d, 9), d, 10)
            col_hi = opaque(c[0] + opaque(off + real(0.5), d, 11), d, 12)
            found = False
            elev = real(0.0)
            for o in range(n_objects):
                if (mask >> o) & 1:
                    lo = d.robot_points + world_ints[d.world_table_objects + 1 + 2 * o]
                    hi = d.robot_points + world_ints[d.world_table_objects + 2 + 2 * o]
                    for i in range(lo, hi):
                        p = to_voxels(cl.position(point_state, d, b, i), d)
                        in_view = p[0] > view_lo and p[0] < view_hi
                        in_column = p[0] > col_lo and p[0] < col_hi
                        side = p[1] < c[1]
                        if not below:
                            side = p[1] > c[1]
                        if in_view and in_column and side:
                            if not found:
                                elev = p[1]
                            elif below:
                                elev = ti.max(elev, p[1])
                            else:
                                elev = ti.min(elev, p[1])
                            found = True
            dist = real(0.0)
            if below:
                if not found:
                    elev = c[1] - real(SIGHT_RANGE)
                dist = c[1] - elev
            else:
                if not found:
                    elev = c[1] + real(SIGHT_RANGE)
                dist = elev - c[1]
            put(step_out, d, b, k + col, ti.min(ti.max(dist, real(0.0)), real(SIGHT_RANGE)) * real(voxel_size))

    @ti.func
    def goal_x(task_ints: ti.template(), d: ti.template(), b, index):
        """BidirectionalWalker-v0's goal `index` (clipped to the drawn ones' width) in simulation units."""
        k = ti.min(ti.max(index, 0), d.goal_width - 2)
        return ti.cast(task_ints[d.task_goals + b * d.goal_width + 1 + k], real) * real(voxel_size)

    @ti.func
    def write(point_state: ti.template(), readback: ti.template(), world_ints: ti.template(),
              task_ints: ti.template(), instance_state: ti.template(), step_out: ti.template(), d: ti.template(), b,
              n_robot, points_valid):
        """The observation of instance b into its step_out row (see the module docstring)."""
        n_objects = world_ints[d.world_table_objects]
        k = 0
        for part in range(task_ints[d.obs_parts]):
            rec = d.obs_parts + 1 + part * OBS_PART.count
            kind = task_ints[rec + OBS_PART.kind]
            o = task_ints[rec + OBS_PART.object]
            if kind == OBS.vel:
                put(step_out, d, b, k, read(readback, d, b, n_objects, o, READBACK.vel_x))
                put(step_out, d, b, k + 1, read(readback, d, b, n_objects, o, READBACK.vel_y))
                k += 2
            elif kind == OBS.ort:
                put(step_out, d, b, k, read(readback, d, b, n_objects, o, READBACK.orientation))
                k += 1
            elif kind == OBS.delta:
                for f in ti.static(range(2)):
                    put(step_out, d, b, k + f, read(readback, d, b, n_objects, o, READBACK.com_x + f)
                        - read(readback, d, b, n_objects, 0, READBACK.com_x + f))
                k += 2
            elif kind == OBS.rel:
                if points_valid:
                    cx = read(readback, d, b, n_objects, 0, READBACK.com_x)
                    cy = read(readback, d, b, n_objects, 0, READBACK.com_y)
                    for i in range(n_robot):
                        p = cl.position(point_state, d, b, i)
                        put(step_out, d, b, k + i, p[0] - cx)
                        put(step_out, d, b, k + n_robot + i, p[1] - cy)
                k += 2 * n_robot
            elif kind == OBS.floor or kind == OBS.ceil:
                sight = task_ints[rec + OBS_PART.sight_dist]
                if points_valid:
                    sensor(point_state, world_ints, step_out, d, b, n_robot, k, kind == OBS.floor, sight,
                           task_ints[rec + OBS_PART.terrain_mask])
                k += 2 * sight + 1
            elif kind == OBS.goal_index:
                put(step_out, d, b, k, ti.cast(instance_state[ix.instance(b, INSTANCE.goal_index_start)], real))
                k += 1
            elif kind == OBS.goal_x:
                gx = goal_x(task_ints, d, b, instance_state[ix.instance(b, INSTANCE.goal_index_start)])
                put(step_out, d, b, k, gx)
                put(step_out, d, b, k + 1, gx - read(readback, d, b, n_objects, 0, READBACK.com_x))
                k += 2
        for q in range(k, d.obs_width):
            put(step_out, d, b, q, real(0.0))

    return SimpleNamespace(write=write, goal_x=goal_x)
