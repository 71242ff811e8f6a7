"""What tasks read after an env step, per object: centre of mass, its velocity, EvoGym's
orientation estimate and the x/y extents (object 0 the robot, then the world's objects in
simulation order). Two copies per instance: at the end of the last env step and at its start
(`shift` moves one to the other), which is what a task's step reward reads (kernels.rewards)."""
import math
from types import SimpleNamespace

import taichi as ti

from ..envs.constants import EVOGYM_PI
from .layout import POINT, READBACK, READBACK_TIME, REWARD


def build_readback(real, ix, geo, cl, fm, robot_hull: bool = False):
    """The read-back functions; `robot_hull` (a weighted reward sum that reads it) computes the
    robot's hull area every step, whatever the call's reward kind."""
    @ti.func
    def robot_com(point_state: ti.template(), d: ti.template(), b, n_robot):
        """The robot's COM: the plain mean of its points (unit masses, spec section 0)."""
        s = ti.Vector([0.0, 0.0], dt=real)
        for i in range(n_robot):
            s += cl.position(point_state, d, b, i)
        return s / ti.cast(n_robot, real)

    int_t = ti.i64 if real == ti.f64 else ti.i32

    @ti.func
    def rounded(v, d: ti.template()):
        """v as computed, a value the compiler cannot see through: Taichi compiles with fast
        math, which lets LLVM reassociate sums and fuse multiply-adds; a bit pattern xor-ed
        with a run-time zero (`Ints.zero`) keeps the order and the rounding of the code, as
        the orientation's clamps need (a last-bit change of one point's cosine near 1 moves
        the estimate by up to 0.0045 rad)."""
        out = v
        for k in ti.static(range(2)):
            out[k] = ti.bit_cast(ti.bit_cast(v[k], int_t) ^ ti.cast(d.zero, int_t), real)
        return out

    @ti.func
    def point_at(point_state: ti.template(), robot_reals: ti.template(), world_reals: ti.template(), d: ti.template(),
                 b, i, initial, placement):
        """Point i now, or at reset where `initial` (a run-time flag: one copy of the code)."""
        p = ti.Vector([0.0, 0.0], dt=real)
        if initial:
            p = cl.initial_position(robot_reals, world_reals, d, b, i, placement)
        else:
            p = cl.position(point_state, d, b, i)
        return p

    @ti.func
    def eigen_mean(point_state: ti.template(), robot_reals: ti.template(), world_reals: ti.template(),
                   d: ti.template(), b, lo, hi, initial, placement):
        """The mean of points [lo, hi) (now, or at reset with `initial`) summed in the order of
        Eigen 3.4's vectorised rowwise().sum(), as EvoGym's C++ orientation does (host twin:
        envs.tasks.sensing.eigen_mean): x_lo, then blocks ((x_i + x_i+1) + (x_i+2 + x_i+3)),
        then the rest one by one. The orientation's clamps turn last-bit differences of this
        COM into jumps of up to 0.0045 rad, so the order matters there."""
        n = hi - lo
        n_blocks = ((n - 1) & ~3) // 4
        acc = point_at(point_state, robot_reals, world_reals, d, b, lo, initial, placement)
        for j in range(n_blocks):
            i = lo + 1 + 4 * j
            pair0 = point_at(point_state, robot_reals, world_reals, d, b, i, initial, placement) \
                + point_at(point_state, robot_reals, world_reals, d, b, i + 1, initial, placement)
            pair1 = point_at(point_state, robot_reals, world_reals, d, b, i + 2, initial, placement) \
                + point_at(point_state, robot_reals, world_reals, d, b, i + 3, initial, placement)
            acc = rounded(acc + rounded(rounded(pair0, d) + rounded(pair1, d), d), d)
        for i in range(lo + 1 + 4 * n_blocks, hi):
            acc = rounded(acc + point_at(point_state, robot_reals, world_reals, d, b, i, initial, placement), d)
        return acc / ti.cast(n, real)

    @ti.func
    def hull_area(point_state: ti.template(), d: ti.template(), b, lo, hi):
        """The area of the convex hull of points [lo, hi) (EvoGym's AreaMaximizer/AreaMinimizer
        measure), by gift wrapping counter-clockwise from the lowest of the leftmost points: the
        next vertex is the point of smallest turn from the current edge's direction (the farthest
        of turns equal within 1e-12), the area the shoelace sum over the vertices. The same march
        as the reference (tests' NumPy tasks, `convex_hull_area`), step for step."""
        start = lo
        for i in range(lo + 1, hi):
            p = cl.position(point_state, d, b, i)
            s = cl.position(point_state, d, b, start)
            if p[0] < s[0] or (p[0] == s[0] and p[1] < s[1]):
                start = i
        area2 = real(0.0)
        cur = start
        direction = ti.Vector([0.0, -1.0], dt=real)
        closed = hi - lo < 3
        two_pi = real(2.0 * math.pi)
        for _ in range(hi - lo + 1):
            if closed:
                break
            p = cl.position(point_state, d, b, cur)
            best = real(1e30)
            for i in range(lo, hi):
                v = cl.position(point_state, d, b, i) - p
                if v[0] * v[0] + v[1] * v[1] > 0:
                    turn = fm.atan2(direction[0] * v[1] - direction[1] * v[0], direction[0] * v[0] + direction[1] * v[1])
                    if turn < 0:
                        turn += two_pi
                    best = ti.min(best, turn)
            nxt = cur
            far = real(-1.0)
            for i in range(lo, hi):
                v = cl.position(point_state, d, b, i) - p
                dist2 = v[0] * v[0] + v[1] * v[1]
                if dist2 > 0:
                    turn = fm.atan2(direction[0] * v[1] - direction[1] * v[0], direction[0] * v[0] + direction[1] * v[1])
                    if turn < 0:
                        turn += two_pi
                    if turn <= best + real(1e-12) and dist2 > far:
                        far = dist2
                        nxt = i
            q = cl.position(point_state, d, b, nxt)
            area2 += p[0] * q[1] - q[0] * p[1]
            direction = q - p
            cur = nxt
            closed = nxt == start
        if not closed:
            p = cl.position(point_state, d, b, cur)
            q = cl.position(point_state, d, b, start)
            area2 += p[0] * q[1] - q[0] * p[1]
        return real(0.5) * area2

    @ti.func
    def object_readback(point_state: ti.template(), robot_reals: ti.template(), world_reals: ti.template(),
                        readback: ti.template(), d: ti.template(), b, o, n_objects, lo, hi, placement, with_area):
        """COM, COM velocity (mean of the points' RK4 velocities), orientation and extents of
        the object with points [lo, hi), into readback[b, after, o, :].

        Orientation (EvoGym's Environment::object_orientation_at_time): the mean angle between
        each point's offset from the COM now and at reset, weighted by the offset's length at
        reset, reflected to 2 pi - angle when the summed cross product is positive (never when a
        point sits exactly at its COM: EvoGym's normalised offset is then NaN, and so is the sum).
        """
        n = ti.cast(hi - lo, real)
        com = ti.Vector([0.0, 0.0], dt=real)
        vel = ti.Vector([0.0, 0.0], dt=real)
        first = cl.position(point_state, d, b, lo)
        low = first
        high = first
        for i in range(lo, hi):
            p = cl.position(point_state, d, b, i)
            com += p
            vel += point_state[ix.point(d, b, POINT.vel, i)]
            low = ti.min(low, p)
            high = ti.max(high, p)
        com = com / n
        vel = vel / n
        # the orientation's own COMs, in EvoGym's summation order
        centre = ti.Vector([0.0, 0.0], dt=real)
        centre0 = ti.Vector([0.0, 0.0], dt=real)
        for k in range(2):  # a loop, not two copies: compile time
            c = eigen_mean(point_state, robot_reals, world_reals, d, b, lo, hi, k == 1, placement)
            if k == 0:
                centre = c
            else:
                centre0 = c
        weighted = real(0.0)
        total = real(0.0)
        cross_sum = real(0.0)
        degenerate = False  # a point exactly at its COM: EvoGym's unit vector is NaN, and so is the sum
        for i in range(lo, hi):
            r = cl.position(point_state, d, b, i) - centre
            r0 = cl.initial_position(robot_reals, world_reals, d, b, i, placement) - centre0
            m = geo.length(r)
            m0 = geo.length(r0)
            u = r
            u0 = r0
            if m > 0:
                u = r / m
            else:
                degenerate = True
            if m0 > 0:
                u0 = r0 / m0
            else:
                degenerate = True
            dot = u.dot(u0)
            if m * m0 < real(1e-7):
                dot = real(0.99999)
            if dot > real(1.0):
                dot = real(0.99999)
            if dot < real(-1.0):
                dot = real(-0.99999)
            weighted += fm.acos(dot) * m0
            total += m0
            cross_sum += u[0] * u0[1] - u[1] * u0[0]
        angle = weighted / total
        if cross_sum > 0 and not degenerate:
            angle = real(2.0 * EVOGYM_PI) - angle
        after = READBACK_TIME.after
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.com_x)] = com[0]
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.com_y)] = com[1]
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.vel_x)] = vel[0]
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.vel_y)] = vel[1]
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.orientation)] = angle
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.width)] = high[0] - low[0]
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.height)] = high[1] - low[1]
        area = real(0.0)
        if with_area:
            area = hull_area(point_state, d, b, lo, hi)
        readback[ix.readback_at(d, b, n_objects, after, o, READBACK.hull_area)] = area

    @ti.func
    def objects_readback(point_state: ti.template(), robot_reals: ti.template(), world_ints: ti.template(),
                         world_reals: ti.template(), readback: ti.template(), d: ti.template(), b, n_robot, placement):
        """Read-back of the robot and of every world object (the world's objects table: count,
        then each object's (first, end) world point); the robot's hull area only for the area
        tasks (it costs a gift-wrapping march)."""
        n_objects = world_ints[d.world_table_objects]
        for o in range(n_objects + 1):  # one loop, so that the read-back is compiled once per call site
            lo, hi = 0, n_robot
            if o > 0:
                lo = d.robot_points + world_ints[d.world_table_objects + 1 + 2 * (o - 1)]
                hi = d.robot_points + world_ints[d.world_table_objects + 2 + 2 * (o - 1)]
            if ti.static(robot_hull):
                object_readback(point_state, robot_reals, world_reals, readback, d, b, o, n_objects, lo, hi,
                                placement, o == 0)
            else:
                object_readback(point_state, robot_reals, world_reals, readback, d, b, o, n_objects, lo, hi,
                                placement, o == 0 and (d.task == REWARD.area_max or d.task == REWARD.area_min))

    @ti.func
    def shift(readback: ti.template(), world_ints: ti.template(), d: ti.template(), b):
        """The read-back at the end of the last env step becomes that of the next step's start."""
        n_objects = world_ints[d.world_table_objects]
        for o in range(n_objects + 1):
            for f in ti.static(range(READBACK.count)):
                readback[ix.readback_at(d, b, n_objects, READBACK_TIME.before, o, f)] = \
                    readback[ix.readback_at(d, b, n_objects, READBACK_TIME.after, o, f)]

    return SimpleNamespace(robot_com=robot_com, objects_readback=objects_readback, shift=shift)
