"""What tasks read after an env step, per object: centre of mass, its velocity and EvoGym's
orientation estimate (object 0 the robot, then the world's objects in simulation order)."""
from types import SimpleNamespace

import taichi as ti

from .layout import POINT, READBACK


def build_readback(real, ix, geo, cl):
    @ti.func
    def robot_com(point_state: ti.template(), d, b, n_robot):
        """The robot's COM: the plain mean of its points (unit masses, spec section 0)."""
        s = ti.Vector([0.0, 0.0], dt=real)
        for i in range(n_robot):
            s += cl.position(point_state, d, b, i)
        return s / ti.cast(n_robot, real)

    @ti.func
    def object_readback(point_state: ti.template(), robot_reals: ti.template(), world_reals: ti.template(),
                        readback: ti.template(), d, b, o, n_objects, lo, hi):
        """COM, COM velocity (mean of the points' RK4 velocities) and orientation of the
        object with points [lo, hi), into readback[b, o, :].

        Orientation (EvoGym's Environment::object_orientation_at_time): the mean angle between
        each point's offset from the COM now and at reset, weighted by the offset's length at
        reset, reflected to 2 pi - angle when the summed cross product is positive.
        """
        n = ti.cast(hi - lo, real)
        com = ti.Vector([0.0, 0.0], dt=real)
        com0 = ti.Vector([0.0, 0.0], dt=real)
        vel = ti.Vector([0.0, 0.0], dt=real)
        for i in range(lo, hi):
            com += cl.position(point_state, d, b, i)
            vel += point_state[ix.point(d, b, POINT.vel, i)]
            com0 += cl.initial_position(robot_reals, world_reals, d, b, i)
        com = com / n
        com0 = com0 / n
        vel = vel / n
        weighted = real(0.0)
        total = real(0.0)
        cross_sum = real(0.0)
        for i in range(lo, hi):
            r = cl.position(point_state, d, b, i) - com
            r0 = cl.initial_position(robot_reals, world_reals, d, b, i) - com0
            m = geo.length(r)
            m0 = geo.length(r0)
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
        readback[ix.readback_at(d, b, n_objects, o, READBACK.com_x)] = com[0]
        readback[ix.readback_at(d, b, n_objects, o, READBACK.com_y)] = com[1]
        readback[ix.readback_at(d, b, n_objects, o, READBACK.vel_x)] = vel[0]
        readback[ix.readback_at(d, b, n_objects, o, READBACK.vel_y)] = vel[1]
        readback[ix.readback_at(d, b, n_objects, o, READBACK.orientation)] = angle

    @ti.func
    def objects_readback(point_state: ti.template(), robot_reals: ti.template(), world_ints: ti.template(),
                         world_reals: ti.template(), readback: ti.template(), d, b, n_robot):
        """Read-back of the robot and of every world object (the world's objects table: count,
        then each object's (first, end) world point)."""
        n_objects = world_ints[d.world_table_objects]
        object_readback(point_state, robot_reals, world_reals, readback, d, b, 0, n_objects, 0, n_robot)
        for o in range(n_objects):
            object_readback(point_state, robot_reals, world_reals, readback, d, b, o + 1, n_objects,
                            d.robot_points + world_ints[d.world_table_objects + 1 + 2 * o],
                            d.robot_points + world_ints[d.world_table_objects + 2 + 2 * o])

    return SimpleNamespace(robot_com=robot_com, objects_readback=objects_readback)
