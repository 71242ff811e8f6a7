"""Springs and time stepping: actuator goals (spec section 5), one RK4 step of the points
under springs, drag, gravity, contact and ground forces (3.1, 3.2), and the
finite-difference velocity the next contacts use (3, step 5)."""
from types import SimpleNamespace

import taichi as ti

from .cells import PARTS
from .layout import EDGE, EDGE_PARAM, POINT, ROBOT_EDGE


def build_integrator(real, ix, geo, cl, fm):
    @ti.func
    def set_actuator_goals(robot_ints: ti.template(), robot_reals: ti.template(), scratch: ti.template(),
                           edge_state: ti.template(), d: ti.template(), b, n_edges, multipliers):
        """Goal length of every driven side: the mean multiplier of the actuators driving it
        times its rest length (section 5). `multipliers`: their offset in scratch."""
        for e in range(n_edges):
            d0 = robot_ints[ix.robot_edge(d, b, e, ROBOT_EDGE.driver0)]
            if d0 >= 0:
                d1 = robot_ints[ix.robot_edge(d, b, e, ROBOT_EDGE.driver1)]
                total = scratch[ix.scratch_at(d, b, multipliers + d0)]
                cnt = 1
                if d1 >= 0:
                    total = total + scratch[ix.scratch_at(d, b, multipliers + d1)]
                    cnt = 2
                L0 = robot_reals[ix.robot_edge_param(d, b, e, EDGE_PARAM.rest)]
                edge_state[ix.edge(d, b, EDGE.goal_length, e)] = total * (L0 / real(cnt))

    @ti.func
    def spring_forces(point_state: ti.template(), edge_state: ti.template(), robot_ints: ti.template(),
                      robot_reals: ti.template(), world_ints: ti.template(), world_reals: ti.template(),
                      world_lists: ti.template(), ph: ti.template(), d: ti.template(), b, stage, n_robot_edges,
                      n_world_edges, n_dynamic):
        """Spring forces of the stage state into POINT.force. The rest lengths are re-based on
        the current lengths during the first stage, whose state is the current one (5)."""
        for part in ti.static(PARTS):
            for k in range(cl.part_count(part, n_robot_edges, n_world_edges)):
                ia, ib, L0, stiffness, e = cl.edge_of(part, robot_ints, robot_reals, world_ints, world_reals,
                                                      world_lists, d, b, k, n_dynamic)
                dv = cl.position(point_state, d, b, ia) - cl.position(point_state, d, b, ib)
                L = geo.length(dv)
                leq = real(0.0)
                if stage == 0:
                    leq = L + ph.rebase * (edge_state[ix.edge(d, b, EDGE.goal_length, e)] - L)
                    edge_state[ix.edge(d, b, EDGE.rest_length, e)] = leq
                else:
                    leq = edge_state[ix.edge(d, b, EDGE.rest_length, e)]
                sd = (stiffness * (L - leq) / L) * dv
                fa = ix.point(d, b, POINT.force, ia)
                fb = ix.point(d, b, POINT.force, ib)
                point_state[fa] = point_state[fa] - sd
                point_state[fb] = point_state[fb] + sd

    @ti.func
    def advance_points(point_state: ti.template(), world_ints: ti.template(), world_lists: ti.template(),
                       ph: ti.template(), d: ti.template(), b, stage, n_robot_points, n_world_points):
        """One RK4 stage for every simulated point: the derivative (springs, drag, gravity,
        contact, ground half-plane, section 3.1), then the stage state, or the final
        increment (fixed points drop theirs, 3.2). The stage state lives in POS/VEL; FORCE is
        zeroed as it is consumed."""
        dt = ph.dt
        weight = real(2.0)
        if stage == 0 or stage == 3:
            weight = real(1.0)
        step_frac = real(0.5)
        if stage == 2:
            step_frac = real(1.0)
        for part in ti.static(PARTS):
            for k in range(cl.part_count(part, n_robot_points, n_world_points)):
                i = cl.point_of(part, world_lists, d, b, k)
                ps = point_state[ix.point(d, b, POINT.pos, i)]
                vs = point_state[ix.point(d, b, POINT.vel, i)]
                if stage == 0:
                    point_state[ix.point(d, b, POINT.stage_pos, i)] = ps
                    point_state[ix.point(d, b, POINT.stage_vel, i)] = vs
                f = point_state[ix.point(d, b, POINT.force, i)] - ph.drag * vs
                point_state[ix.point(d, b, POINT.force, i)] = ti.Vector([0.0, 0.0], dt=real)
                f[1] -= ph.gravity
                f += point_state[ix.point(d, b, POINT.contact_force, i)]
                if ps[1] < 0:
                    nf = -ph.ground_stiffness * ps[1]
                    f[1] += nf
                    f[0] += -real(10.0) * ph.ground_friction * nf * ti.cast(fm.tanh(ph.ground_friction * nf * vs[0]),
                                                                         real)
                kp = dt * vs
                kv = dt * f
                if stage == 0:
                    point_state[ix.point(d, b, POINT.rk_dpos, i)] = kp
                    point_state[ix.point(d, b, POINT.rk_dvel, i)] = kv
                elif stage < 3:
                    point_state[ix.point(d, b, POINT.rk_dpos, i)] = point_state[ix.point(d, b, POINT.rk_dpos, i)] + weight * kp
                    point_state[ix.point(d, b, POINT.rk_dvel, i)] = point_state[ix.point(d, b, POINT.rk_dvel, i)] + weight * kv
                p0 = point_state[ix.point(d, b, POINT.stage_pos, i)]
                v0 = point_state[ix.point(d, b, POINT.stage_vel, i)]
                if stage < 3:
                    point_state[ix.point(d, b, POINT.pos, i)] = p0 + kp * step_frac
                    point_state[ix.point(d, b, POINT.vel, i)] = v0 + kv * step_frac
                elif ti.static(part == 1) and cl.is_fixed(world_ints, d, i):
                    point_state[ix.point(d, b, POINT.pos, i)] = p0
                    point_state[ix.point(d, b, POINT.vel, i)] = v0
                else:
                    point_state[ix.point(d, b, POINT.pos, i)] = (
                        p0 + (point_state[ix.point(d, b, POINT.rk_dpos, i)] + kp) / real(6.0))
                    point_state[ix.point(d, b, POINT.vel, i)] = (
                        v0 + (point_state[ix.point(d, b, POINT.rk_dvel, i)] + kv) / real(6.0))

    @ti.func
    def rk4_step(point_state: ti.template(), edge_state: ti.template(), robot_ints: ti.template(),
                 robot_reals: ti.template(), world_ints: ti.template(), world_reals: ti.template(),
                 world_lists: ti.template(), ph: ti.template(), d: ti.template(), b, n_robot_points, n_robot_edges,
                 n_world_points, n_world_edges, n_dynamic):
        """Classic RK4 on (pos, vel) with contact forces and rest lengths frozen (3.2)."""
        for stage in range(4):  # a runtime loop: unrolled, it costs ~0.5 s of every kernel load
            spring_forces(point_state, edge_state, robot_ints, robot_reals, world_ints, world_reals, world_lists,
                          ph, d, b, stage, n_robot_edges, n_world_edges, n_dynamic)
            advance_points(point_state, world_ints, world_lists, ph, d, b, stage, n_robot_points, n_world_points)

    @ti.func
    def finite_difference_velocity(point_state: ti.template(), world_lists: ti.template(), ph: ti.template(),
                                   d: ti.template(), b, n_robot_points, n_world_points):
        """vel_true = (pos - pos_last) / dt for the next contacts, and contact forces cleared."""
        for part in ti.static(PARTS):
            for k in range(cl.part_count(part, n_robot_points, n_world_points)):
                i = cl.point_of(part, world_lists, d, b, k)
                pos = point_state[ix.point(d, b, POINT.pos, i)]
                point_state[ix.point(d, b, POINT.vel_true, i)] = (pos - point_state[ix.point(d, b, POINT.pos_last, i)]) / ph.dt
                point_state[ix.point(d, b, POINT.pos_last, i)] = pos
                point_state[ix.point(d, b, POINT.contact_force, i)] = ti.Vector([0.0, 0.0], dt=real)

    return SimpleNamespace(set_actuator_goals=set_actuator_goals, rk4_step=rk4_step,
                           finite_difference_velocity=finite_difference_velocity)
