"""The controllers' forward pass inside the kernel: target length multipliers of the robot's
actuators, chosen every `DECISION_PERIOD` env steps (open loop: every step). Networks are
the research code's (spec section 8): modular (one MLP per actuator on its 3x3 neighbourhood)
and global (one MLP on the whole body); `controllers.spec` is their torch reference.

Scratch layout per instance: [0, 3 * robot_cells) volume, vx, vy per robot cell; then
N_HIDDEN hidden units; then the multipliers (one per actuator); then the network input.
"""
from types import SimpleNamespace

import taichi as ti

from ..controllers.constants import MAX_MULTIPLIER, MIN_MULTIPLIER, N_FEATURES, N_HIDDEN, OFFSET_SHIFT
from .layout import CELL, CONTROLLER, DECISION_PERIOD, POINT, ROBOT_COUNT


def scratch_width(robot_cells: int, actuator_width: int, n_inputs: int) -> int:
    return 3 * robot_cells + N_HIDDEN + actuator_width + max(1, n_inputs)


DOT_UNROLL = 8  # terms of a dot product per loop iteration (see `dot`)


def build_controllers(real, ix, fm):
    @ti.func
    def hidden_offset(d: ti.template()):
        return 3 * d.robot_cells

    @ti.func
    def multiplier_offset(d: ti.template()):
        return 3 * d.robot_cells + N_HIDDEN

    @ti.func
    def clip(x):
        return ti.min(ti.max(x, real(MIN_MULTIPLIER)), real(MAX_MULTIPLIER))

    @ti.func
    def dot(weights: ti.template(), scratch: ti.template(), d: ti.template(), b, w_first, x_first, n):
        """sum_i weights[w_first + i] * scratch[x_first + i], added in i order, DOT_UNROLL terms a
        loop iteration. Same bits as one term a iteration; the fewer iterations matter on Mesa's
        lavapipe, which ends any loop once an invocation has run 65,535 loop iterations in all
        (a modular controller on a 5x5 body ran 22 x 32 x 73 in one decision)."""
        acc = real(0.0)
        for c in range((n + DOT_UNROLL - 1) // DOT_UNROLL):
            for u in ti.static(range(DOT_UNROLL)):
                i = c * DOT_UNROLL + u
                if i < n:
                    acc += weights[w_first + i] * scratch[ix.scratch_at(d, b, x_first + i)]
        return acc

    @ti.func
    def sigmoid(x):
        return real(1.0) / (real(1.0) + fm.exp(-x))

    @ti.func
    def cell_features(point_state: ti.template(), robot_ints: ti.template(), scratch: ti.template(), d: ti.template(),
                      b, nc):
        """Volume (shoelace area over TR, TL, BL, BR, /0.01 - 1) and mean corner velocity."""
        for c in range(nc):
            q_tl = robot_ints[ix.robot_cell(d, b, c, CELL.tl)]
            q_tr = robot_ints[ix.robot_cell(d, b, c, CELL.tr)]
            q_br = robot_ints[ix.robot_cell(d, b, c, CELL.br)]
            q_bl = robot_ints[ix.robot_cell(d, b, c, CELL.bl)]
            p1 = point_state[ix.point(d, b, POINT.pos, q_tr)]
            p2 = point_state[ix.point(d, b, POINT.pos, q_tl)]
            p3 = point_state[ix.point(d, b, POINT.pos, q_bl)]
            p4 = point_state[ix.point(d, b, POINT.pos, q_br)]
            twice = (p1[0] * p2[1] - p2[0] * p1[1]) + (p2[0] * p3[1] - p3[0] * p2[1]) \
                + (p3[0] * p4[1] - p4[0] * p3[1]) + (p4[0] * p1[1] - p1[0] * p4[1])
            area = real(0.5) * ti.abs(twice)
            v = (point_state[ix.point(d, b, POINT.vel, q_tl)] + point_state[ix.point(d, b, POINT.vel, q_tr)]
                 + point_state[ix.point(d, b, POINT.vel, q_br)] + point_state[ix.point(d, b, POINT.vel, q_bl)]) / real(4.0)
            scratch[ix.scratch_at(d, b, 3 * c + 0)] = area / real(0.01) - real(1.0)
            scratch[ix.scratch_at(d, b, 3 * c + 1)] = v[0]
            scratch[ix.scratch_at(d, b, 3 * c + 2)] = v[1]

    @ti.func
    def feature(robot_ints: ti.template(), scratch: ti.template(), d: ti.template(), b, c, f):
        """Feature f of robot cell c (c < 0: empty or outside the box -> one-hot of empty)."""
        x = real(0.0)
        if c < 0:
            if f == 0:
                x = real(1.0)
        elif f < 5:
            if robot_ints[ix.robot_cell(d, b, c, CELL.material)] == f:
                x = real(1.0)
        else:
            x = scratch[ix.scratch_at(d, b, 3 * c + (f - 5))]
        return x

    @ti.func
    def grid_cell(robot_ints: ti.template(), d: ti.template(), b, n_act_width, W, H, r, c):
        """Robot cell index at body row r, column c, or -1 when empty or outside the body."""
        v = -1
        if r >= 0 and r < H and c >= 0 and c < W:
            v = robot_ints[ix.robot_control(d, b, n_act_width + r * W + c)]
        return v

    @ti.func
    def decide(point_state: ti.template(), robot_ints: ti.template(), scratch: ti.template(),
               actions: ti.template(), weights: ti.template(), rec_obs: ti.template(), rec_act: ti.template(),
               d: ti.template(), b, t):
        """Multipliers for env step t into scratch: open loop every step; the fixed and the
        network controllers at every decision (and held in between)."""
        n_act = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.actuators)]
        A_OFF = multiplier_offset(d)
        H_OFF = hidden_offset(d)
        if d.controller == CONTROLLER.open_loop:
            for a in range(n_act):
                # one row per env step of the episode, or a single row (stepping one step a call)
                scratch[ix.scratch_at(d, b, A_OFF + a)] = clip(actions[b, ti.min(t, d.action_rows - 1), a])
        elif t % DECISION_PERIOD == 0:
            k = t // DECISION_PERIOD
            s_time = real(k % 2)  # the research time signal: 0 at even decisions, 1 at odd
            if d.controller == CONTROLLER.fixed:
                for a in range(n_act):
                    scratch[ix.scratch_at(d, b, A_OFF + a)] = real(1.0) + (s_time - real(OFFSET_SHIFT))
            else:
                A = d.control_width - d.max_height * d.max_width
                H = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.height)]
                W = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.width)]
                Hg = d.global_height
                Wg = d.global_width
                n_in = d.n_inputs
                cell_features(point_state, robot_ints, scratch, d, b, robot_ints[ix.robot_count(d, b, ROBOT_COUNT.cells)])
                n_units = n_act
                if d.controller == CONTROLLER.global_:
                    n_units = 1  # one hidden layer for the whole body
                IN_OFF = A_OFF + A
                w0 = b * d.weights_width
                for a in range(n_units):
                    c = robot_ints[ix.robot_control(d, b, a)]
                    row = robot_ints[ix.robot_cell(d, b, c, CELL.row)]
                    col = robot_ints[ix.robot_cell(d, b, c, CELL.col)]
                    for i in range(n_in):  # the observation, once per unit
                        x = s_time
                        if d.controller == CONTROLLER.modular and i < 9 * N_FEATURES:
                            m = i // N_FEATURES
                            x = feature(robot_ints, scratch, d, b, grid_cell(
                                robot_ints, d, b, A, W, H, row + m // 3 - 1, col + m % 3 - 1), i % N_FEATURES)
                        elif d.controller == CONTROLLER.global_ and i < N_FEATURES * Hg * Wg:
                            g = i // N_FEATURES
                            x = feature(robot_ints, scratch, d, b, grid_cell(
                                robot_ints, d, b, A, W, H, g // Wg - (Hg - H), g % Wg), i % N_FEATURES)
                        scratch[ix.scratch_at(d, b, IN_OFF + i)] = x
                        if d.record != 0:
                            rec_obs[b, k, a, i] = x
                    for j in range(N_HIDDEN):
                        h = weights[w0 + n_in * N_HIDDEN + j]
                        acc = dot(weights, scratch, d, b, w0 + j * n_in, IN_OFF, n_in)
                        scratch[ix.scratch_at(d, b, H_OFF + j)] = ti.max(h + acc, real(0.0))
                    if d.controller == CONTROLLER.modular:
                        w2 = n_in * N_HIDDEN + N_HIDDEN
                        out = weights[w0 + w2 + N_HIDDEN]
                        acc = dot(weights, scratch, d, b, w0 + w2, H_OFF, N_HIDDEN)
                        mult = real(1.0) + (sigmoid(out + acc) - real(OFFSET_SHIFT))
                        scratch[ix.scratch_at(d, b, A_OFF + a)] = clip(mult)
                if d.controller == CONTROLLER.global_:
                    n_out = Hg * Wg
                    w2 = n_in * N_HIDDEN + N_HIDDEN
                    for a in range(n_act):
                        c = robot_ints[ix.robot_control(d, b, a)]
                        o = (robot_ints[ix.robot_cell(d, b, c, CELL.row)] + (Hg - H)) * Wg \
                            + robot_ints[ix.robot_cell(d, b, c, CELL.col)]
                        out = weights[w0 + w2 + n_out * N_HIDDEN + o]
                        acc = dot(weights, scratch, d, b, w0 + w2 + o * N_HIDDEN, H_OFF, N_HIDDEN)
                        mult = real(1.0) + (sigmoid(out + acc) - real(OFFSET_SHIFT))
                        scratch[ix.scratch_at(d, b, A_OFF + a)] = clip(mult)
            if d.record != 0:
                for a in range(n_act):
                    rec_act[b, k, a] = scratch[ix.scratch_at(d, b, A_OFF + a)]

    return SimpleNamespace(decide=decide, multiplier_offset=multiplier_offset)
