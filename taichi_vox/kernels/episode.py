"""The episode kernel: `advance` runs env steps for every instance, one instance per thread.

Each instance goes through whole env steps with plain serial loops, so results never depend
on the batch or on thread scheduling; no atomics. An env step (spec section 3) is a decision
of the controller, then `substeps` substeps of: contact forces, RK4, edge projection,
finite-difference velocity and the instability test; then, with read-back on, every object's
COM, velocity, orientation and extents (`readback`, the step's start kept) and, when the call
scores a task, its reward and termination (`rewards`: the episode return per instance; the
paper's protocol instead ends an episode at its goal line). The phases live in their own
modules as Taichi functions; this module only orders them. A kernel costs its own load time
(~2-3 s warm on CPU, growing with its size), so there is one per precision and arch, in two
variants: without the read-back and task rewards (the paper's runs: they add ~0.5 s to every
load) and with them (tasks, parity checks), and one more per weighted reward sum of a
registered task (`reward_terms`: its terms, a Taichi function's among them, compiled in). The
reset is folded in (the first call of an episode resets, even for 0 steps).
"""
from functools import lru_cache
import inspect

import taichi as ti

from ..envs.constants import VOXEL_SIZE
from .cells import build_cells
from .contacts import build_contacts
from .controllers import build_controllers
from .deck import build_deck
from .geometry import build_geometry
from .ieee_math import build_ieee_math
from .integrator import build_integrator
from .layout import (CANDIDATES, CPU_SPREAD, DECK, EDGE, EDGE_PARAM, INSTANCE, KEPT_AT_RESET, KERNEL_ARGUMENTS, POINT,
                     REAL_PARAMS, REWARD, ROBOT_COUNT, ROBOT_LIST, STEP_OUT, WORLD_COUNT, build_indexing,
                     group_table_offsets)
from .observations import build_observations
from .projection import build_projection
from .readback import build_readback
from .rewards import build_rewards, needs_robot_hull
from .runtime import compiled_cache


@compiled_cache
@lru_cache(maxsize=None)
def episode_kernels(precision: str, arch: str = "cpu", with_readback: bool = False, reward_terms: tuple = ()):
    """The compile-once episode kernel ``advance`` for one float precision ('f64' or 'f32')
    and arch. Its arguments are `layout.KERNEL_ARGUMENTS`, in that order. `reward_terms` (a
    registered task's weighted sum, `envs.tasks.base.RewardTerm`s) compiles a variant of the
    read-back kernel of its own, which scores that sum (`rewards.build_rewards`)."""
    if reward_terms and not with_readback:
        raise ValueError("a weighted reward sum needs the read-back variant (with_readback=True)")
    real = ti.f64 if precision == "f64" else ti.f32
    # One instance per thread. Taichi's CPU backend splits a parallel range into one contiguous
    # block per thread but never smaller than 512 iterations, so a batch below 513 robots would
    # run on one thread: on CPU the parallel range is spread by CPU_SPREAD and only every
    # CPU_SPREAD-th iteration does work (the idle ones cost nanoseconds).
    spread = CPU_SPREAD if arch == "cpu" else 1
    block_dim = 1 if arch == "cpu" else 64
    vec2 = ti.types.vector(2, real)
    nd = {"i": ti.types.ndarray(dtype=ti.i32), "r": ti.types.ndarray(dtype=real),
          "v": ti.types.ndarray(dtype=vec2), "w": ti.types.ndarray(dtype=real)}
    Reals = ti.types.struct(**{n: real for n in REAL_PARAMS})

    ix = build_indexing()
    geo = build_geometry(real)
    fm = build_ieee_math(real)
    cl = build_cells(real, ix)
    deck = build_deck(real, ix, geo, cl)
    contacts = build_contacts(real, ix, geo, cl, deck, fm)
    integrator = build_integrator(real, ix, geo, cl, fm)
    projection = build_projection(real, ix, geo, cl, deck)
    controllers = build_controllers(real, ix, fm)
    readback_ = build_readback(real, ix, geo, cl, fm, robot_hull=needs_robot_hull(reward_terms))
    rewards = build_rewards(real, ix, tuple(reward_terms))
    observations = build_observations(real, ix, cl, VOXEL_SIZE)
    group_offsets = ti.func(group_table_offsets)

    @ti.func
    def load_reals(reals: ti.template()):
        """Physics constants and the call's real parameters as locals."""
        return Reals(**{n: reals[i] for i, n in ti.static(enumerate(REAL_PARAMS))})

    @ti.func
    def reset_instance(point_state: ti.template(), edge_state: ti.template(), boxes: ti.template(),
                       com_trace: ti.template(), episode_return: ti.template(), instance_state: ti.template(),
                       candidates: ti.template(),
                       world_lists: ti.template(), robot_ints: ti.template(), robot_reals: ti.template(),
                       world_ints: ti.template(), world_reals: ti.template(), d: ti.template(), b):
        """Start state of instance b: robot and world at rest, goals at rest lengths (section 2)."""
        n_robot = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.points)]
        placement = instance_state[ix.instance(b, INSTANCE.placement)]
        for i in range(n_robot):
            point_state[ix.point(d, b, POINT.pos, i)] = cl.initial_position(robot_reals, world_reals, d, b, i,
                                                                            placement)
        for j in range(world_ints[d.world_table_count + WORLD_COUNT.points]):
            i = d.robot_points + j
            point_state[ix.point(d, b, POINT.pos, i)] = cl.initial_position(robot_reals, world_reals, d, b, i,
                                                                            placement)
        for i in range(d.points):
            z = ti.Vector([0.0, 0.0], dt=real)
            point_state[ix.point(d, b, POINT.vel, i)] = z
            point_state[ix.point(d, b, POINT.vel_true, i)] = z
            point_state[ix.point(d, b, POINT.contact_force, i)] = z
            point_state[ix.point(d, b, POINT.force, i)] = z
            point_state[ix.point(d, b, POINT.pos_last, i)] = point_state[ix.point(d, b, POINT.pos, i)]
        for e in range(robot_ints[ix.robot_count(d, b, ROBOT_COUNT.edges)]):
            L0 = robot_reals[ix.robot_edge_param(d, b, e, EDGE_PARAM.rest)]
            edge_state[ix.edge(d, b, EDGE.goal_length, e)] = L0
            edge_state[ix.edge(d, b, EDGE.rest_length, e)] = L0
        for e in range(world_ints[d.world_table_count + WORLD_COUNT.edges]):
            L0 = world_reals[ix.world_edge_param(d, e, EDGE_PARAM.rest)]
            edge_state[ix.edge(d, b, EDGE.goal_length, d.robot_edges + e)] = L0
            edge_state[ix.edge(d, b, EDGE.rest_length, d.robot_edges + e)] = L0
        for c in range(world_ints[d.world_table_count + WORLD_COUNT.cells]):
            cl.update_cell_box(point_state, robot_ints, world_ints, boxes, d, b, d.robot_cells + c)
        for q in range(robot_ints[ix.robot_count(d, b, ROBOT_COUNT.surface)]):
            candidates[ix.candidate(d, b, CANDIDATES.robot_sweep, q)] = \
                robot_ints[ix.robot_list(d, b, ROBOT_LIST.surface, q)]
        for k in ti.static(range(INSTANCE.count)):
            if ti.static(k not in KEPT_AT_RESET):
                instance_state[ix.instance(b, k)] = 0
        deck.activate_all(point_state, instance_state, world_lists, candidates, boxes, robot_ints, world_ints, d, b)
        com_trace[b, 0] = readback_.robot_com(point_state, d, b, n_robot)
        episode_return[b] = real(0.0)

    @ti.func
    def substep(point_state: ti.template(), edge_state: ti.template(), boxes: ti.template(),
                instance_state: ti.template(), candidates: ti.template(), world_lists: ti.template(),
                robot_ints: ti.template(), robot_reals: ti.template(), world_ints: ti.template(),
                world_reals: ti.template(), trace_box: ti.template(), ph: ti.template(), d: ti.template(), b, t):
        """One substep (section 3); returns whether the instability rule fired (section 6)."""
        n_robot = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.points)]
        n_robot_edges = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.edges)]
        n_surf = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.surface)]
        n_dynamic = world_ints[d.world_table_count + WORLD_COUNT.dynamic_points]
        n_world_points = instance_state[ix.instance(b, INSTANCE.n_world_points)]
        n_world_edges = instance_state[ix.instance(b, INSTANCE.n_world_edges)]
        n_world_surf = instance_state[ix.instance(b, INSTANCE.n_world_surface)]
        groups = d.world_table_groups
        G = world_ints[groups]
        GP, GE, GC, CL = group_offsets(G)
        n_static = world_ints[groups + 1]
        static_list = groups + CL + world_ints[groups + CL - 1]  # static surface cells, sorted by x
        rigid_list = static_list + n_static
        # 1. contact forces from the current positions and vel_true (the previous substep's
        # last pass, or the reset, cleared them)
        robot_box = contacts.robot_surface_boxes(point_state, robot_ints, world_ints, boxes, d, b)
        if n_dynamic > 0:
            deck.update_group_boxes(point_state, instance_state, robot_ints, world_ints, boxes, trace_box, d, b, t,
                                    robot_box)
        n_near = contacts.near_world_cells(boxes, world_ints, world_reals, candidates, instance_state, ph, d, b,
                                           robot_box, static_list, n_static)
        contacts.sort_sweeps(boxes, candidates, d, b, n_surf, n_world_surf)
        close_pairs = contacts.cell_pairs(point_state, robot_ints, world_ints, world_reals, instance_state, boxes,
                                          candidates, ph, d, b, n_surf, n_near, n_world_surf, static_list, n_static)
        # 2.+3. rest lengths and RK4 with contact forces frozen
        integrator.rk4_step(point_state, edge_state, robot_ints, robot_reals, world_ints, world_reals, world_lists,
                            ph, d, b, n_robot, n_robot_edges, n_world_points, n_world_edges, n_dynamic)
        # 4. edge-length projection
        projection.project_edges(point_state, robot_ints, robot_reals, world_ints, world_reals, world_lists, ph,
                                 d, b, n_robot, n_robot_edges, n_world_points, n_world_edges, n_dynamic)
        projection.project_rigid_cells(point_state, instance_state, robot_ints, robot_reals, world_ints,
                                       world_reals, ph, d, b, robot_ints[ix.robot_count(d, b, ROBOT_COUNT.rigid)],
                                       rigid_list, world_ints[groups + 2])
        # 5. finite-difference velocity for the next contacts
        integrator.finite_difference_velocity(point_state, world_lists, ph, d, b, n_robot, n_world_points)
        # 6. instability: too many overlapping non-neighbour surface pairs
        return 2 * close_pairs > n_surf

    def advance(
        ints: nd["i"], reals: nd["r"],
        point_state: nd["v"], edge_state: nd["r"], boxes: nd["r"], scratch: nd["r"], readback: nd["r"],
        com_trace: nd["v"], episode_return: nd["r"], instance_state: nd["i"], candidates: nd["i"], world_lists: nd["i"],
        robot_ints: nd["i"], robot_reals: nd["r"], world_ints: nd["i"], world_reals: nd["r"],
        actions: nd["r"], weights: nd["w"], rec_obs: nd["r"], rec_act: nd["r"],
        trace_state: nd["v"], trace_box: nd["r"],
        task_ints: nd["i"], step_out: nd["r"],
    ):
        ti.loop_config(block_dim=block_dim)
        for slot in range(ints[0] * spread):
            if slot % spread != 0:
                continue
            b = slot // spread
            d = ix.load_ints(ints)
            ph = load_reals(reals)
            n_robot = robot_ints[ix.robot_count(d, b, ROBOT_COUNT.points)]
            n_steps = d.n_steps
            requested = instance_state[ix.instance(b, INSTANCE.reset_request)] != 0
            if requested:
                n_steps = 0  # reset alone: the next call steps it
            if d.reset != 0 or requested:
                reset_instance(point_state, edge_state, boxes, com_trace, episode_return, instance_state, candidates,
                               world_lists, robot_ints, robot_reals, world_ints, world_reals, d, b)
                if ti.static(with_readback):
                    if d.readback != 0:
                        readback_.objects_readback(point_state, robot_reals, world_ints, world_reals, readback, d,
                                                   b, n_robot, instance_state[ix.instance(b, INSTANCE.placement)])
            call_reward = real(0.0)  # the stepping API's outputs of this call
            call_terminated = False
            call_unstable = False
            stepped = False
            for _ in range(n_steps):
                if instance_state[ix.instance(b, INSTANCE.done)] != 0:
                    break
                # a launch may run part of one env step, substeps [first_sub, last_sub) (`substep_first`,
                # `substep_count`; the whole step but on a loop-capped device, `buffers._launch_step`):
                # a later part goes on only with an instance still inside that step
                first_sub = d.substep_first
                last_sub = ti.min(d.substeps, first_sub + d.substep_count)
                if first_sub > 0 and instance_state[ix.instance(b, INSTANCE.substep_next)] != first_sub:
                    break
                t = instance_state[ix.instance(b, INSTANCE.t)]
                if first_sub == 0:
                    if d.deck_mode == DECK.lazy:
                        deck.take_over_reached_groups(point_state, instance_state, world_lists, candidates, boxes,
                                                      robot_ints, world_ints, trace_state, trace_box, d, b, t,
                                                      n_robot)
                    elif d.deck_mode == DECK.record and t == 0:
                        deck.record_state(point_state, world_ints, trace_state, d, b, 0)
                    # the controller's multipliers -> goals of the driven sides
                    controllers.decide(point_state, robot_ints, scratch, actions, weights, rec_obs, rec_act, d, b, t)
                    integrator.set_actuator_goals(robot_ints, robot_reals, scratch, edge_state, d, b,
                                                  robot_ints[ix.robot_count(d, b, ROBOT_COUNT.edges)],
                                                  controllers.multiplier_offset(d))
                unstable = False
                for _sub in range(first_sub, last_sub):
                    unstable = substep(point_state, edge_state, boxes, instance_state, candidates, world_lists,
                                       robot_ints, robot_reals, world_ints, world_reals, trace_box, ph, d, b, t)
                    if unstable:
                        break
                    if d.deck_mode == DECK.lazy and instance_state[ix.instance(b, INSTANCE.violated)] != 0:
                        break
                violated = d.deck_mode == DECK.lazy and instance_state[ix.instance(b, INSTANCE.violated)] != 0
                if last_sub < d.substeps and not unstable and not violated:
                    instance_state[ix.instance(b, INSTANCE.substep_next)] = last_sub  # the next launch goes on
                    break
                instance_state[ix.instance(b, INSTANCE.substep_next)] = 0
                if violated:
                    instance_state[ix.instance(b, INSTANCE.done)] = 1  # re-run with every group simulated
                    break
                if d.deck_mode == DECK.record:
                    deck.record_state(point_state, world_ints, trace_state, d, b, t + 1)
                if ti.static(with_readback):
                    if d.readback != 0:
                        if d.deck_mode == DECK.lazy:  # what reads the world sees its untouched groups' state
                            deck.sync_untouched_groups(point_state, instance_state, world_ints, trace_state, d, b,
                                                       t + 1)
                        readback_.shift(readback, world_ints, d, b)  # the step's start
                if unstable:  # EvoGym keeps the last snapshot, and the step ends the episode
                    instance_state[ix.instance(b, INSTANCE.unstable)] = 1
                    instance_state[ix.instance(b, INSTANCE.done)] = 1
                    instance_state[ix.instance(b, INSTANCE.t)] = t + 1
                    com_trace[b, t + 1] = com_trace[b, t]
                else:
                    com = readback_.robot_com(point_state, d, b, n_robot)
                    instance_state[ix.instance(b, INSTANCE.t)] = t + 1
                    com_trace[b, t + 1] = com
                    if ti.static(with_readback):
                        if d.readback != 0:
                            readback_.objects_readback(point_state, robot_reals, world_ints, world_reals, readback,
                                                       d, b, n_robot,
                                                       instance_state[ix.instance(b, INSTANCE.placement)])
                    if d.task == REWARD.paper and com[0] > ph.goal_x:
                        instance_state[ix.instance(b, INSTANCE.goal)] = 1
                        instance_state[ix.instance(b, INSTANCE.done)] = 1
                if ti.static(with_readback):
                    if d.task != REWARD.paper:  # the task's reward and termination (kernels.rewards)
                        out = rewards.outcome(readback, instance_state, world_ints, task_ints, ph, d, b, unstable)
                        episode_return[b] = episode_return[b] + out[0]  # (no atomic: one thread per instance)
                        call_reward += out[0]
                        if out[1] != 0:
                            call_terminated = True
                            instance_state[ix.instance(b, INSTANCE.done)] = 1
                        if out[2] != 0:
                            instance_state[ix.instance(b, INSTANCE.goal)] = 1
                stepped = True
                if unstable:
                    call_unstable = True
                    break
                if t + 1 >= d.episode_steps:
                    instance_state[ix.instance(b, INSTANCE.done)] = 1
            if ti.static(with_readback):
                if d.observe != 0 and (stepped or d.reset != 0 or requested):
                    # the stepping API's row: observation, reward, flags (kernels.observations)
                    observations.write(point_state, readback, world_ints, task_ints, instance_state, step_out, d, b,
                                       n_robot, not call_unstable)
                    truncated = instance_state[ix.instance(b, INSTANCE.t)] >= d.episode_steps and not call_terminated
                    step_out[ix.step_out_at(d, b, d.obs_width + STEP_OUT.reward)] = call_reward
                    step_out[ix.step_out_at(d, b, d.obs_width + STEP_OUT.terminated)] = ti.cast(call_terminated, real)
                    step_out[ix.step_out_at(d, b, d.obs_width + STEP_OUT.truncated)] = ti.cast(truncated, real)
            # last, a loop of run-time length 2: it runs whole only if no loop cap cut a loop
            # before it (`devices.loop_capped`: one count per SIMD group, never reset)
            canary = 0
            for _ in range(d.zero + 2):
                canary += 1
            if canary == 2:
                instance_state[ix.instance(b, INSTANCE.launch_whole)] = 1

    declared = [name for name, _ in KERNEL_ARGUMENTS]
    params = list(inspect.signature(advance).parameters)
    if params != declared:
        raise RuntimeError(f"advance's arguments {params} differ from layout.KERNEL_ARGUMENTS {declared}")
    return ti.kernel(advance)


@compiled_cache
@lru_cache(maxsize=None)
def snapshot_kernel(precision: str, arch: str = "cpu"):
    """A small kernel of its own: every point's position and velocity into a compact
    (N, 2, points) array, the snapshot a gymnasium step reads, so that the rest of the state
    stays on the device."""
    real = ti.f64 if precision == "f64" else ti.f32
    vec = ti.types.ndarray(dtype=ti.types.vector(2, real))

    @ti.kernel
    def copy_positions_velocities(point_state: vec, out: vec, n_instances: ti.i32, n_points: ti.i32):
        for b, i in ti.ndrange(n_instances, n_points):
            out[(b * 2 + 0) * n_points + i] = point_state[(b * POINT.count + POINT.pos) * n_points + i]
            out[(b * 2 + 1) * n_points + i] = point_state[(b * POINT.count + POINT.vel) * n_points + i]

    return copy_positions_velocities
