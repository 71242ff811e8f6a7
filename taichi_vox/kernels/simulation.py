"""Device state of one batch of episodes, and the one place that calls the episode kernel.

`BatchSimulation` allocates every buffer the kernel declares (`layout.KERNEL_ARGUMENTS`) by
name, packs the robots' and the world's topology tables into the four pooled arrays, and
advances the batch in chunks of env steps. It also records and caches the lazy deck's shared
trajectory (`shared_deck`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import taichi as ti
import torch

from ..envs.constants import ROBOT_NAME
from ..envs.placement import check_bodies_fit
from ..envs.tasks.manipulation import BIWALK_MAX_GOALS
from ..envs.voxel_object import VOXEL, build_voxel_object
from ..envs.worlds import EPISODE_STEPS, World
from ..physics_config import EVOGYM_PHYSICS, PhysicsConfig
from .batch import RobotBatch, TerrainArrays, pack_robots, pack_terrain
from .controllers import scratch_width as controller_scratch_width
from .episode import episode_kernels, snapshot_kernel
from .layout import (BOX, CANDIDATES, CELL, CONTROLLER, CONTROLLER_KIND,
                     DECISION_PERIOD, DECK, EDGE, INSTANCE, KERNEL_ARGUMENTS, MAX_GROUPS, OBS, OBS_PART, POINT, READBACK, READBACK_TIME, REWARD, ROBOT_COUNT, ROBOT_INT_TABLES,
                     ROBOT_REAL_TABLES, STEP_OUT, WORLD_COUNT, WORLD_INT_TABLES, WORLD_REAL_TABLES, group_table_offsets,
                     int_params, real_params)
from .launch import PreparedLaunch
from .rewards import TaskRules

KERNEL_ARGUMENT_NAMES = tuple(name for name, _ in KERNEL_ARGUMENTS)
from .runtime import compiled_cache, ensure_runtime, vector_ndarray


@dataclass
class ControllerPlan:
    """What the kernel needs to know about the controller of one batch."""

    kind: int  # layout.CONTROLLER
    actions: np.ndarray  # open-loop multipliers (N, steps, A), or a dummy
    weights: torch.Tensor | np.ndarray  # (N, P), or a dummy
    n_inputs: int = 0
    grid: tuple[int, int] = (1, 1)  # the global controller's grid
    record: bool = False

    @classmethod
    def fixed(cls, record: bool = False) -> "ControllerPlan":
        """The fixed controller (no weights)."""
        return cls(CONTROLLER.fixed, np.zeros((1, 1, 1)), np.zeros((1, 1)), record=record)

    @classmethod
    def network(cls, name: str, weights, n_inputs: int, grid: tuple[int, int], record: bool = False) -> "ControllerPlan":
        """A network controller by name ('modular', 'global') with per-robot weights (N, P)."""
        if name not in CONTROLLER_KIND or CONTROLLER_KIND[name] == CONTROLLER.fixed:
            raise ValueError(f"unknown network controller {name!r}")
        return cls(CONTROLLER_KIND[name], np.zeros((1, 1, 1)), weights, int(n_inputs), tuple(grid), record)

    @classmethod
    def open_loop(cls, actions: np.ndarray) -> "ControllerPlan":
        """Target length multipliers (N, steps, A) given for every env step."""
        return cls(CONTROLLER.open_loop, actions, np.zeros((1, 1)))

    def subset(self, idx: np.ndarray) -> "ControllerPlan":
        """The plan of the robots `idx` of the batch."""
        actions = self.actions if self.kind != CONTROLLER.open_loop else self.actions[idx]
        weights = self.weights
        if self.kind in (CONTROLLER.modular, CONTROLLER.global_):
            weights = weights[torch.as_tensor(idx)] if isinstance(weights, torch.Tensor) else weights[idx]
        return replace(self, actions=np.ascontiguousarray(actions), weights=weights)


FIXED_PLAN = ControllerPlan(CONTROLLER.fixed, np.zeros((1, 1, 1)), np.zeros((1, 1)))
READBACK_FIELDS = READBACK.names  # the columns of `object_state`


@dataclass(frozen=True)
class SharedDeck:
    """The movable world's trajectory when no robot is near it, shared by a batch.

    ``state`` (T+1, 3, D): position, velocity and finite-difference velocity of every dynamic
    world point after each env step; ``boxes`` (T, G, 8): per group and env step, the union of
    its surface cells' boxes over the step's substeps, then that box grown by the static cells
    touching the group's points (the box a robot must stay away from).
    """

    state: np.ndarray
    boxes: np.ndarray
    coupled: tuple[tuple[int, int], ...] = ()  # groups merged for it (`batch.pack_terrain`)


def _probe_robot(world: World):
    """One rigid voxel far to the right of the world: it never touches it."""
    x_cells = int(np.ceil(world.terrain.positions[:, 0].max() / VOXEL)) + 20
    return pack_robots([build_voxel_object(np.array([[1]]), (x_cells, 1))])


COUPLING_ROUNDS = 3  # recordings of a deck whose groups touch, merging the touching ones each time


@compiled_cache
@lru_cache(maxsize=8)
def shared_deck(world: World, precision: str, arch: str, steps: int,
                physics: PhysicsConfig = EVOGYM_PHYSICS) -> SharedDeck | None:
    """Record the untouched movable world of `world` for `steps` env steps (None when nothing
    moves, when a world places its objects per instance, or when there are more groups than a
    lazy deck tracks: then every instance simulates all of them).

    Groups that touch each other on the untouched trajectory (a contact couples them:
    Traverser-v0's stacked blocks) are merged and the deck recorded again: first those whose
    cells' boxes meet at some env step, then, if a contact still couples two, those whose boxes
    grown by the static cells touching their points meet.
    """
    arch = ensure_runtime(arch)
    if not world.soft_terrain or getattr(world, "placements", None) is not None:
        return None
    probe = BatchSimulation(_probe_robot(world), world, precision, arch, lazy_deck=False, physics=physics)
    plain = probe.terrain.point_group
    coupled: tuple[tuple[int, int], ...] = ()
    for round_ in range(COUPLING_ROUNDS):
        probe.use_coupled_groups(coupled)
        t = probe.terrain
        if t.n_groups == 0 or t.n_groups > MAX_GROUPS:
            return None
        real = ti.f64 if precision == "f64" else ti.f32
        nt = int(t.count[WORLD_COUNT.dynamic_points])
        state = vector_ndarray(real, (steps + 1, 3, nt))
        boxes = np.tile(np.array([np.inf, -np.inf, np.inf, -np.inf] * 2, dtype=probe.real_np),
                        (steps, t.n_groups, 1))
        probe.run(steps, FIXED_PLAN, deck_mode=DECK.record, trace=(state, boxes), goal_x=np.inf)
        infl = t.influence_box
        boxes[:, :, 4] = np.minimum(boxes[:, :, 0], infl[:, 0])
        boxes[:, :, 5] = np.maximum(boxes[:, :, 1], infl[:, 1])
        boxes[:, :, 6] = np.minimum(boxes[:, :, 2], infl[:, 2])
        boxes[:, :, 7] = np.maximum(boxes[:, :, 3], infl[:, 3])
        if probe.istate[0, INSTANCE.violated] == 0:
            return SharedDeck(state.to_numpy(), boxes, coupled)
        touching = _touching_groups(boxes[:, :, 4 if round_ > 0 else 0:][:, :, :4])
        if len(touching) == 0:
            return None
        # the merged groups' pairs, named by a plain group of each (pack_terrain's numbering)
        dyn = plain >= 0
        plain_of = np.zeros(t.n_groups, dtype=np.int64)
        plain_of[t.point_group[dyn]] = plain[dyn]
        coupled = tuple(sorted(set(coupled) | {(int(plain_of[g]), int(plain_of[h])) for g, h in touching}))
    return None


def _touching_groups(boxes: np.ndarray) -> np.ndarray:
    """Pairs (g, h), g < h, of groups whose boxes (T, G, 4: x0 x1 y0 y1) meet at some step."""
    x0, x1, y0, y1 = (boxes[:, :, k] for k in range(4))
    meet = ((x0[:, :, None] <= x1[:, None, :]) & (x0[:, None, :] <= x1[:, :, None])
            & (y0[:, :, None] <= y1[:, None, :]) & (y0[:, None, :] <= y1[:, :, None])).any(axis=0)
    return np.argwhere(np.triu(meet, 1))


def static_keys(t: TerrainArrays, point_offset: int) -> np.ndarray:
    """The key of the static cells' binary search (`contacts.first_static`): each static surface
    cell's box left edge at the world's default placement, in the static list's order."""
    _, _, _, cl = group_table_offsets(t.n_groups)
    start = cl + int(t.groups[cl - 1])
    cells = t.groups[start:start + int(t.groups[1])]
    corners = t.cell[cells][:, CELL.tl:CELL.tl + 4] - point_offset
    return t.pos0[corners][..., 0].min(axis=1)


def _pool(tables: dict[str, np.ndarray], order: tuple[str, ...], per_instance: bool, dtype):
    """Concatenate tables (in the declared order) into one array; their offsets by name.

    Per instance: each table is (N, ...) and the pool (N, stride), instance-major."""
    if per_instance:
        n = len(next(iter(tables.values())))
        parts = [np.asarray(tables[k], dtype=dtype).reshape(n, -1) for k in order]
        sizes = [p.shape[1] for p in parts]
        pooled = np.ascontiguousarray(np.concatenate(parts, axis=1)).reshape(-1)
    else:
        parts = [np.asarray(tables[k], dtype=dtype).reshape(-1) for k in order]
        sizes = [len(p) for p in parts]
        pooled = np.ascontiguousarray(np.concatenate(parts))
    offsets = dict(zip(order, np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)))
    return pooled, offsets, int(sum(sizes))


class BatchSimulation:
    """Device state of one batch of episodes in one world; the kernel advances it in chunks.

    A batch shares its world's static topology, so every instance is in the same world:
    instances in different worlds are different batches. With `lazy_deck` (the default) a
    world's movable parts are split into groups (the bridge's spans between pillars, a
    package) and an instance simulates a group only from the env step a robot comes near it;
    until then the group follows the shared untouched trajectory, bit for bit. An instance
    whose robot reaches a group faster than foreseen is flagged by the kernel and re-run with
    every group simulated, so results never depend on the option.
    """

    def __init__(self, batch: RobotBatch, world: World, precision: str, arch: str = "cpu",
                 lazy_deck: bool = True, physics: PhysicsConfig = EVOGYM_PHYSICS):
        if not isinstance(world, World):
            raise TypeError(f"a batch simulates one World, got {type(world).__name__}")
        self.batch = batch
        self.world = world
        self.precision = precision
        self.arch = arch
        self.lazy_deck = lazy_deck
        self.physics = physics
        self.real_np = np.float64 if precision == "f64" else np.float32
        self.real_torch = torch.float64 if precision == "f64" else torch.float32
        self.terrain: TerrainArrays = pack_terrain(world, batch.pos0.shape[1])
        self.advance_kernel = None  # chosen per run (with or without read-back and task rewards)
        self.deck: SharedDeck | None = None
        self.deck_mode = DECK.eager
        self.eager_reruns = 0  # instances re-run with the whole deck (lazy assumption failed)
        self._snapshot_buffer = None  # compact (pos, vel) copy for the stepping API, made on first use
        self._pack_topology()

    @classmethod
    def from_bodies(cls, bodies, world: World, connections=None, robot_origin: tuple[int, int] | None = None,
                    precision: str = "f64", arch: str = "cpu", lazy_deck: bool = True,
                    physics: PhysicsConfig = EVOGYM_PHYSICS) -> "BatchSimulation":
        """A batch of `bodies` (validated material matrices) in `world`, each built at the world's
        robot cell (or `robot_origin`) with its `connections` (None: fully 4-connected; one (2, k)
        array for all; or one entry per body, None or EvoGym's (2, k) array). The one constructor
        that evaluation, the gymnasium environments and rendering use, so the one place that
        refuses a body overlapping the world (`envs.placement`)."""
        if not isinstance(physics, PhysicsConfig):
            raise TypeError(f"physics must be a PhysicsConfig, got {type(physics).__name__}")
        origin = world.robot_origin if robot_origin is None else tuple(robot_origin)
        check_bodies_fit(world, bodies, origin)  # EvoGym's refusal of a robot overlapping the world
        if connections is None or (isinstance(connections, np.ndarray) and connections.ndim == 2):
            connections = [connections] * len(bodies)
        given = len(connections) if hasattr(connections, "__len__") and not isinstance(connections, str) else None
        if given != len(bodies):
            raise ValueError(f"connections must give one entry (None or a (2, k) array) per body: "
                             f"{type(connections).__name__ if given is None else given} for {len(bodies)} bodies")
        robots = [build_voxel_object(b, origin) if c is None else build_voxel_object(b, origin, connections=c)
                  for b, c in zip(bodies, connections)]
        return cls(pack_robots(robots), world, precision, ensure_runtime(arch), lazy_deck, physics)

    # --- named readers -------------------------------------------------------------------
    def time(self) -> np.ndarray:
        """(N,) env steps each instance has run since its reset."""
        return self.istate[:, INSTANCE.t].astype(np.int64)

    def unstable(self) -> np.ndarray:
        """(N,) bool: the instance's episode ended on an unstable step."""
        return self.istate[:, INSTANCE.unstable] != 0

    def goal_reached(self) -> np.ndarray:
        """(N,) bool: the instance's episode ended at its goal."""
        return self.istate[:, INSTANCE.goal] != 0

    def observations(self):
        """(N, D) the observations the last stepping call wrote (a view of the output rows)."""
        return self.step_out[:, :self.obs_width]

    def robot_points(self) -> np.ndarray:
        """(N,) points of each instance's robot."""
        return self.batch.count[:, ROBOT_COUNT.points].astype(np.int64)

    def robot_actuators(self) -> np.ndarray:
        """(N,) actuators of each instance's robot."""
        return self.batch.n_actuators.astype(np.int64)

    def cell_quads(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Corner point indices (cells, 4) TL, TR, BR, BL and materials of instance i's robot
        cells, then the world's (point indices into `point_state`)."""
        n_cells = int(self.batch.count[i, ROBOT_COUNT.cells])
        robot, world = self.batch.cell[i, :n_cells], self.terrain.cell
        corners = np.concatenate([robot[:, CELL.tl:CELL.tl + 4], world[:, CELL.tl:CELL.tl + 4]])
        return corners, np.concatenate([robot[:, CELL.material], world[:, CELL.material]])

    def use_coupled_groups(self, coupled: tuple[tuple[int, int], ...]):
        """Pack the world with the movable groups `coupled` merged (`batch.pack_terrain`), as the
        shared deck that this batch follows was recorded."""
        if coupled != getattr(self, "_coupled", ()):
            self._coupled = coupled
            self.terrain = pack_terrain(self.world, self.batch.pos0.shape[1], coupled)
            self._pack_topology()

    def _pack_topology(self):
        b, t = self.batch, self.terrain
        self.robot_ints, robot_off, self.robot_int_stride = _pool(
            {"count": b.count, "edges": b.edge, "cells": b.cell, "lists": b.lists, "controls": b.ctrl},
            ROBOT_INT_TABLES, True, np.int32)
        self.world_ints, world_off, _ = _pool(
            {"count": t.count, "edges": t.edge, "cells": t.cell, "fixed": t.fixed, "dynamic": t.dynamic,
             "groups": t.groups, "point_group": t.point_group, "objects": t.objects}, WORLD_INT_TABLES, False,
            np.int32)
        self.robot_reals, robot_real_off, self.robot_real_stride = _pool(
            {"edge_params": b.edgef, "initial_positions": b.pos0}, ROBOT_REAL_TABLES, True, self.real_np)
        self.world_reals, world_real_off, _ = _pool(
            {"edge_params": t.edgef, "initial_positions": t.pos0, "static_keys": static_keys(t, b.pos0.shape[1]),
             "placements": self.world.placements if self.world.placements is not None else np.zeros(0)},
            WORLD_REAL_TABLES, False, self.real_np)
        # the topology never changes during a run: keep it on the device (on CUDA a numpy
        # argument is copied to the device at every call)
        for name in ("robot_ints", "world_ints", "robot_reals", "world_reals"):
            table = getattr(self, name)
            dev = ti.ndarray(dtype=ti.i32 if table.dtype == np.int32 else (ti.f64 if self.precision == "f64" else ti.f32),
                             shape=table.shape)
            dev.from_numpy(table)
            setattr(self, name, dev)
        self.table_offsets = {**{f"robot_table_{k}": v for k, v in robot_off.items()},
                              **{f"world_table_{k}": v for k, v in world_off.items()},
                              **{f"robot_real_table_{k}": v for k, v in robot_real_off.items()},
                              **{f"world_real_table_{k}": v for k, v in world_real_off.items()}}

    def _f(self, a):
        return np.ascontiguousarray(a, dtype=self.real_np)

    def run(self, steps: int, plan: ControllerPlan, chunk: int | None = None, on_chunk=None,
            deck_mode: int | None = None, trace=None, goal_x: float | None = None, readback: bool = False,
            task: TaskRules | None = None):
        """Reset, then advance `steps` env steps in kernel calls of `chunk` steps each.

        `on_chunk(sim, steps_done)` is called after every kernel call (e.g. to record frames);
        the whole deck is then simulated, so that it sees the world's true state. With
        `readback`, every object's COM, COM velocity, orientation and extents are written at
        reset and after every env step (``object_state()``; a lazy deck's untouched groups
        then take their recorded state every env step). With `task` (kernels.rewards), the kernel scores every env step with that task's
        reward (``episode_return``) and ends episodes by its termination rules instead of the
        world's goal line (read-back on).
        """
        if task is not None:
            readback = True
        if deck_mode is None:
            deck_mode = DECK.eager
            if self.lazy_deck and self.world.soft_terrain and on_chunk is None:
                self.deck = shared_deck(self.world, self.precision, self.arch, max(steps, EPISODE_STEPS),
                                        self.physics)
                if self.deck is not None:
                    deck_mode = DECK.lazy
                    self.use_coupled_groups(self.deck.coupled)
        self._readback = readback
        self._allocate(steps, plan, deck_mode, trace, goal_x, readback, task)
        chunk = chunk or steps
        done_steps = 0
        first = True  # the first call also resets every instance (even for 0 steps)
        while first or done_steps < steps:
            n = min(chunk, steps - done_steps)
            self._call(reset=first, n_steps=n)
            first = False
            done_steps += n
            if on_chunk is not None:
                on_chunk(self, done_steps)
            if self.istate[:, INSTANCE.done].all():
                break
        if deck_mode == DECK.lazy:
            self._rerun_flagged(steps, plan)

    # --- stepping one env step per call (the gymnasium API) ------------------------------
    def start(self, episode_steps: int, readback: bool = False, task: TaskRules | None = None,
              out_torch: bool = False, placements: np.ndarray | None = None):
        """Allocate for stepping with per-step actions (`step`) and reset every instance.

        Episodes end in the kernel at `episode_steps` (no goal line), and with `task` also by
        its termination rules. With read-back (or `task`) and `lazy_deck`, a movable world's
        groups no robot is near follow the shared deck; an instance whose robot reaches one
        faster than foreseen is replayed from its reset with every group simulated
        (`_replay_flagged`), so every call's results are an eager run's. Actions are given per call:
        (N, actuators) multipliers. With `task`, every call writes each stepped or reset
        instance's observation, reward and flags (`outputs`; on CUDA with `out_torch` a torch
        tensor on the device). `placements`: each instance's start (`World.placements`), by
        default the world's default one.
        """
        A = max(1, int(self.batch.n_actuators.max()))
        self._actions = np.ones((self.batch.size, 1, A), dtype=self.real_np)
        plan = ControllerPlan(CONTROLLER.open_loop, self._actions, np.zeros((1, 1)))
        deck_mode, self._history = DECK.eager, None
        if self.lazy_deck and self.world.soft_terrain and (readback or task is not None):
            self.deck = shared_deck(self.world, self.precision, self.arch, max(episode_steps, EPISODE_STEPS),
                                    self.physics)
            if self.deck is not None:
                deck_mode = DECK.lazy
                self.use_coupled_groups(self.deck.coupled)
                # each instance's actions since its reset, for a replay (`_replay_flagged`)
                self._history = np.ones((self.batch.size, episode_steps, A), dtype=self.real_np)
        self._start_args = (episode_steps, readback, task, out_torch)
        self._allocate(episode_steps, plan, deck_mode, None, np.inf, readback or task is not None, task,
                       observe=task is not None, out_torch=out_torch)
        self.istate[:, INSTANCE.placement] = self.world.default_placement if placements is None else placements
        self._call(reset=True, n_steps=0)
        # the stepping calls, prepared once: their arguments never change object (kernels.launch)
        self._step_launch = self._prepare_launch(self._ints(reset=False, n_steps=1))
        self._reset_launch = self._prepare_launch(self._ints(reset=False, n_steps=0))

    def step(self, actions: np.ndarray, reset: np.ndarray | None = None):
        """One env step of every running instance with `actions` (N, actuators) (clipped to
        the action limits in the kernel); instances with `reset` set are reset instead of
        stepped (gymnasium's next-step autoreset). One kernel call."""
        self._actions[:, 0, :actions.shape[1]] = actions
        if reset is not None:
            self.istate[:, INSTANCE.reset_request] = reset
        if self._history is not None:
            t = np.minimum(self.istate[:, INSTANCE.t], self._history.shape[1] - 1)
            self._history[np.arange(self.batch.size), t] = self._actions[:, 0]
        self._step_launch.launch()
        if self._history is not None and self.istate[:, INSTANCE.violated].any():
            self._replay_flagged()

    def _replay_flagged(self):
        """Stepping with a lazy deck: replay every instance the kernel flagged (its robot
        reached a group on the shared trajectory faster than foreseen) from its reset, one
        instance at a time with every group simulated, through the actions it was given, and
        take over that run's state, so that this call's outputs are an eager run's."""
        per_instance = ("point_state", "edge_state", "boxes", "scratch", "readback", "com_trace", "episode_return",
                        "instance_state", "candidates", "world_lists", "step_out")
        N = self.batch.size
        for b in np.flatnonzero(self.istate[:, INSTANCE.violated]):
            self.eager_reruns += 1
            sub = BatchSimulation(self.batch.subset(np.array([b])), self.world, self.precision, self.arch,
                                  lazy_deck=False, physics=self.physics)
            sub.use_coupled_groups(self.terrain_coupling())  # the same table layout as this batch's
            episode_steps, readback, task, _ = self._start_args
            sub.start(episode_steps, readback, task, placements=self.istate[b:b + 1, INSTANCE.placement])
            sub._goal_table[0] = self._goal_table[b]
            sub.reset_instances(np.ones(1, dtype=bool))  # (with the goals in place)
            for s in range(int(self.istate[b, INSTANCE.t]) + 1):
                sub.step(self._history[b:b + 1, s])
            for name in per_instance:
                mine, theirs = self._buffers[name], sub._buffers[name]
                host = isinstance(mine, (np.ndarray, torch.Tensor))
                arr, row = (mine, theirs) if host else (mine.to_numpy(), theirs.to_numpy())
                if arr.shape[0] != N * row.shape[0] and not (arr.ndim > 1 and arr.shape[0] == N):
                    continue  # not allocated in this mode (a placeholder)
                arr.reshape(N, -1)[b] = torch.as_tensor(row).reshape(-1) if isinstance(arr, torch.Tensor) \
                    else np.asarray(row).reshape(-1)
                if not host:
                    mine.from_numpy(arr)

    def terrain_coupling(self) -> tuple[tuple[int, int], ...]:
        """The movable groups merged in this batch's packing (`use_coupled_groups`)."""
        return getattr(self, "_coupled", ())

    def reset_instances(self, mask: np.ndarray):
        """Reset the instances in `mask` now, without stepping the others."""
        self.istate[:, INSTANCE.reset_request] = mask
        self._reset_launch.launch()

    def set_placements(self, mask: np.ndarray, placements: np.ndarray):
        """The placement (`World.placements`) the instances in `mask` start from at their next reset."""
        self.istate[mask, INSTANCE.placement] = placements[mask]

    def set_goals(self, mask: np.ndarray, n_goals: np.ndarray, goals: np.ndarray):
        """BidirectionalWalker-v0's goals (voxels; (N, width) with n_goals (N,) of them valid)
        of the instances in `mask`, for their next reset."""
        rows = self._goal_table[mask]
        rows[:, 0] = n_goals[mask]
        rows[:, 1:1 + goals.shape[1]] = goals[mask]
        self._goal_table[mask] = rows

    def outputs(self):
        """(observations (N, D), rewards (N,), terminated (N,), truncated (N,)) of the last
        call, views of the kernel's output rows (numpy, or torch with `out_torch`); the flags
        as 0/1 reals."""
        out, D = self.step_out, self.obs_width
        return (out[:, :D], out[:, D + STEP_OUT.reward], out[:, D + STEP_OUT.terminated],
                out[:, D + STEP_OUT.truncated])

    def point_state(self) -> np.ndarray:
        """(N, 2, points, 2) float64: every point's position and velocity (RK4 state), copied
        on the device into a compact buffer first (one host transfer of just these)."""
        N, _, n_points = self.pstate_shape
        if self._snapshot_buffer is None or self._snapshot_buffer.shape[0] != N * 2 * n_points:
            real = ti.f64 if self.precision == "f64" else ti.f32
            self._snapshot_buffer = vector_ndarray(real, (N * 2 * n_points,))
        snapshot_kernel(self.precision, self.arch)(self.pstate, self._snapshot_buffer, N, n_points)
        return self._snapshot_buffer.to_numpy().reshape(N, 2, n_points, 2).astype(np.float64)

    # --- the kernel call -------------------------------------------------------------------
    def _allocate(self, steps: int, plan: ControllerPlan, deck_mode: int, trace, goal_x, readback: bool,
                  task: TaskRules | None = None, observe: bool = False, out_torch: bool = False):
        """Every buffer of `layout.KERNEL_ARGUMENTS`, by name, and the call's int params."""
        b, t = self.batch, self.terrain
        N = b.size
        self.deck_mode = deck_mode
        real = ti.f64 if self.precision == "f64" else ti.f32
        CR, PR, ER = b.cell.shape[1], b.pos0.shape[1], b.edge.shape[1]
        A = b.ctrl.shape[1] - b.max_shape[0] * b.max_shape[1]
        n_points = PR + len(t.pos0)
        n_edges = ER + len(t.edge)
        n_box_rows = CR + len(t.cell) + t.n_groups
        cand_width = max(CR, len(t.cell))
        act_width = max(1, int(t.count[WORLD_COUNT.dynamic_points] + t.count[WORLD_COUNT.dynamic_edges]))
        scratch_width = controller_scratch_width(CR, A, plan.n_inputs)
        n_objects = len(self.world.objects)
        # state, flattened (see kernels.layout); numpy arrays are written through by the kernel
        self.pstate_shape = (N, POINT.count, n_points)
        self.pstate = vector_ndarray(real, (int(np.prod(self.pstate_shape)),))
        self.obj_state = ti.ndarray(dtype=real, shape=(
            N * READBACK_TIME.count * (n_objects + 1) * READBACK.count if readback else 1,))
        self.istate = np.zeros((N, INSTANCE.count), dtype=np.int32)
        self.istate[:, INSTANCE.placement] = self.world.default_placement
        self.episode_return = np.zeros(N, dtype=self.real_np)
        self.com_trace = np.full((N, steps + 1, 2), np.nan, dtype=self.real_np)
        buffers = {
            "point_state": self.pstate,
            "edge_state": ti.ndarray(dtype=real, shape=(N * EDGE.count * n_edges,)),
            "boxes": ti.ndarray(dtype=real, shape=(N * n_box_rows * BOX.count,)),
            "scratch": ti.ndarray(dtype=real, shape=(N * scratch_width,)),
            "readback": self.obj_state,
            "com_trace": self.com_trace,
            "episode_return": self.episode_return,
            "instance_state": self.istate.reshape(-1),
            "candidates": ti.ndarray(dtype=ti.i32, shape=(N * CANDIDATES.count * cand_width,)),
            "world_lists": ti.ndarray(dtype=ti.i32, shape=(N * act_width,)),
            "robot_ints": self.robot_ints, "robot_reals": self.robot_reals,
            "world_ints": self.world_ints, "world_reals": self.world_reals,
        }
        if deck_mode == DECK.lazy:
            trace_state, trace_box = self.deck.state, self.deck.boxes  # recorded in this precision
        elif deck_mode == DECK.record:
            trace_state, trace_box = trace
        else:
            trace_state = np.zeros((1, 3, 1, 2), dtype=self.real_np)
            trace_box = np.zeros((1, 1, 8), dtype=self.real_np)
        buffers["trace_state"], buffers["trace_box"] = trace_state, trace_box.reshape(-1)
        D = -(-steps // DECISION_PERIOD)
        if plan.record:
            rows = A if plan.kind == CONTROLLER.modular else 1
            self.rec_obs = np.full((N, D, rows, max(1, plan.n_inputs)), np.nan, dtype=self.real_np)
            self.rec_act = np.full((N, D, A), np.nan, dtype=self.real_np)
        else:
            self.rec_obs = np.zeros((1, 1, 1, 1), dtype=self.real_np)
            self.rec_act = np.zeros((1, 1, 1), dtype=self.real_np)
        self.record = plan.record
        buffers["rec_obs"], buffers["rec_act"] = self.rec_obs, self.rec_act
        weights = plan.weights
        if isinstance(weights, torch.Tensor):
            device = "cuda" if self.arch == "cuda" else "cpu"
            weights = weights.to(device=device, dtype=self.real_torch).contiguous()
        else:
            weights = self._f(weights)
        weights_width = weights.shape[1]
        buffers["weights"] = weights.reshape(-1)
        actions = plan.actions
        if not (isinstance(actions, np.ndarray) and actions.dtype == self.real_np and actions.flags.c_contiguous):
            actions = self._f(actions)
        buffers["actions"] = actions  # (the stepping API writes its actions through this array)
        self._shape = dict(
            n_instances=N, points=n_points, edges=n_edges, box_rows=n_box_rows, robot_cells=CR,
            robot_points=PR, robot_edges=ER, candidate_width=cand_width, world_list_width=act_width,
            robot_list_width=b.lists.shape[2], scratch_width=scratch_width, weights_width=weights_width,
            control_width=b.ctrl.shape[1], trace_groups=trace_box.shape[1], episode_steps=steps,
            robot_int_stride=self.robot_int_stride, robot_real_stride=self.robot_real_stride,
            **self.table_offsets, controller=plan.kind, n_inputs=plan.n_inputs, global_height=plan.grid[0],
            global_width=plan.grid[1], max_height=b.max_shape[0], max_width=b.max_shape[1],
            record=int(plan.record), deck_mode=deck_mode, readback=int(readback), substeps=self.physics.substeps,
            action_rows=actions.shape[1], task=REWARD.paper, task_object=0, zero=0,
            placed_lo=self.world.placed_points[0], placed_hi=self.world.placed_points[1])
        self._task_tables(task if observe else None, out_torch, buffers)
        goal = self.world.goal_x if goal_x is None else goal_x
        task_values = None
        if task is not None:
            names = [o.name for o in self.world.objects]
            if task.task_object is not None and task.task_object not in names:
                raise ValueError(f"{task.task_id}'s reward reads the object {task.task_object!r}, which world "
                                 f"{self.world.name!r} does not have")
            self._shape.update(task=task.kind,
                               task_object=0 if task.task_object is None else 1 + names.index(task.task_object))
            goal, task_values = np.inf, task.values  # the task's own termination rules end episodes
        self.task = task
        # two variants: the read-back and task rewards cost ~0.5 s of every kernel load, which
        # the paper's runs (fitness from the COM trace) need not pay
        self.advance_kernel = episode_kernels(self.precision, self.arch, with_readback=bool(readback) or task is not None)
        buffers["reals"] = np.asarray(real_params(self.physics, goal, t.static_width, task_values,
                                                  self._static_shift()), dtype=self.real_np)
        self._buffers = buffers

    def _task_tables(self, task: TaskRules | None, out_torch: bool, buffers: dict):
        """The task table (observation parts, BidirectionalWalker-v0's goals) and the stepping
        API's output rows, with their int params (`layout`)."""
        N = self.batch.size
        names = [o.name for o in self.world.objects]
        records, D, goal_width = [], 0, 2
        if task is not None:
            if len(names) > 31:
                raise ValueError(f"world {self.world.name!r} has {len(names)} objects: a sensor sees at most 31")
            n_points = self.batch.count[:, ROBOT_COUNT.points]
            D = int(max(sum(p.size(n) for p in task.observation) for n in n_points))
            for p in task.observation:
                for name in (p.object, *p.terrain):
                    if name != ROBOT_NAME and name not in names:
                        raise ValueError(f"{task.task_id}'s observation reads the object {name!r}, which world "
                                         f"{self.world.name!r} does not have")
                obj = 0 if p.object == ROBOT_NAME else 1 + names.index(p.object)
                mask = sum(1 << names.index(n) for n in p.terrain)
                records += [getattr(OBS, p.kind), obj, p.sight_dist, mask]
            if task.kind == REWARD.biwalk:
                goal_width = 1 + BIWALK_MAX_GOALS
        parts = np.array([len(records) // OBS_PART.count, *records], dtype=np.int32)
        self._goal_table = np.zeros((N, goal_width), dtype=np.int32)
        self.task_ints = np.concatenate([parts, self._goal_table.reshape(-1)])
        self._goal_table = self.task_ints[len(parts):].reshape(N, goal_width)  # a view: written through
        self.obs_width = D
        width = D + STEP_OUT.count
        if out_torch and self.arch == "cuda":
            self.step_out = torch.zeros((N, width), dtype=self.real_torch, device="cuda")
        else:
            self.step_out = np.zeros((N, width), dtype=self.real_np)
            if out_torch:
                self.step_out = torch.from_numpy(self.step_out)  # shares the array's memory
        buffers["task_ints"] = self.task_ints
        buffers["step_out"] = self.step_out.reshape(-1) if task is not None else np.zeros(1, dtype=self.real_np)
        self._shape.update(observe=int(task is not None), obs_width=D, step_out_width=width, obs_parts=0,
                           task_goals=len(parts), goal_width=goal_width)

    def _static_shift(self) -> float:
        """How far a placement moves a point from the world's default placement (x), bounding how
        far a static cell's box is from its search key."""
        w = self.world
        if w.placements is None:
            return 0.0
        lo, hi = w.placed_points
        return float(np.abs(w.placements[:, :, 0] - w.terrain.positions[lo:hi, 0][None]).max())

    def _ints(self, reset: bool, n_steps: int) -> np.ndarray:
        return np.asarray(int_params(**self._shape, reset=int(reset), n_steps=n_steps), dtype=np.int32)

    def _arguments(self, ints: np.ndarray) -> tuple:
        return tuple(ints if name == "ints" else self._buffers[name] for name in KERNEL_ARGUMENT_NAMES)

    def _prepare_launch(self, ints: np.ndarray) -> PreparedLaunch:
        return PreparedLaunch(self.advance_kernel, self._arguments(ints))

    def _call(self, reset: bool, n_steps: int):
        self.advance_kernel(*self._arguments(self._ints(reset, n_steps)))

    def _rerun_flagged(self, steps: int, plan: ControllerPlan):
        """Re-run, with the whole deck simulated, the instances the kernel flagged."""
        idx = np.flatnonzero(self.istate[:, INSTANCE.violated])
        if len(idx) == 0:
            return
        self.eager_reruns = len(idx)
        sub = BatchSimulation(self.batch.subset(idx), self.world, self.precision, self.arch, lazy_deck=False,
                              physics=self.physics)
        sub.run(steps, plan.subset(idx), readback=self._readback, task=self.task)
        self.istate[idx] = sub.istate
        self.com_trace[idx] = sub.com_trace
        self.episode_return[idx] = sub.episode_return
        if self.record:
            self.rec_obs[idx] = sub.rec_obs
            self.rec_act[idx] = sub.rec_act
        pstate = self.pstate_array()
        pstate[idx] = sub.pstate_array()
        self.pstate.from_numpy(pstate.reshape(-1, 2))
        if self._readback:
            rows = self.obj_state.to_numpy().reshape(self.batch.size, -1)
            rows[idx] = sub.obj_state.to_numpy().reshape(len(idx), -1)
            self.obj_state.from_numpy(rows.reshape(-1))

    def object_state(self) -> np.ndarray:
        """(N, 1 + world objects, READBACK.count) read-back after the last env step (robot
        first, then the world objects in ``world.objects`` order; columns layout.READBACK)."""
        n = len(self.world.objects) + 1
        state = self.obj_state.to_numpy().reshape(self.batch.size, READBACK_TIME.count, n, READBACK.count)
        return state[:, READBACK_TIME.after].astype(np.float64)

    def pstate_array(self) -> np.ndarray:
        """The per-point state as (N, POINT.count, points, 2)."""
        return self.pstate.to_numpy().reshape(*self.pstate_shape, 2)

    def positions(self) -> np.ndarray:
        """Current point positions (N, PR + PT, 2): robot points first, then the world's
        (groups an instance left on the shared trajectory are read from it)."""
        pos = self.pstate_array()[:, POINT.pos].astype(np.float64)
        if self.deck_mode == DECK.lazy:
            dyn = self.terrain.dynamic
            for k, (ordinals, _, _) in enumerate(self.terrain.group_slices()):
                for i in np.flatnonzero(((self.istate[:, INSTANCE.active_groups] >> k) & 1) == 0):
                    pos[i, dyn[ordinals]] = self.deck.state[self.istate[i, INSTANCE.t], 0, ordinals]
        return pos
