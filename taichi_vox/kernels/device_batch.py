"""One batch of episodes on the device: its packed topology, named readers and chunked runs.

`DeviceBatch` packs the robots' and the world's topology tables into the four pooled arrays
(`batch.pool_tables`) and keeps them on the device, reads the batch's state by name, and runs
it in chunks of env steps in the deck mode it is given. `simulation.BatchSimulation` adds the
choice of the lazy deck, the re-run of flagged instances and the stepping API; the lazy deck's
recording (`deck_recording`) runs a plain `DeviceBatch` probe.
"""
from __future__ import annotations

import numpy as np
import taichi as ti
import torch

from ..envs.placement import check_bodies_fit
from ..envs.voxel_object import build_voxel_object
from ..envs.worlds import World
from ..physics_config import EVOGYM_PHYSICS, PhysicsConfig
from .batch import RobotBatch, TerrainArrays, pack_robots, pack_terrain, pool_tables, static_keys
from .buffers import KernelBuffers
from .controller_plan import ControllerPlan
from .devices import loop_capped
from .layout import (CELL, DECK, INSTANCE, POINT, READBACK, READBACK_TIME, ROBOT_COUNT, ROBOT_INT_TABLES,
                     ROBOT_REAL_TABLES, WORLD_INT_TABLES, WORLD_REAL_TABLES)
from .rewards import TaskRules
from .runtime import ensure_runtime

# Backends whose kernel may run several env steps in one launch. On Vulkan and Metal a launch runs
# one env step (or a part of one: `buffers.KernelBuffers._launch_step`): Mesa's lavapipe, the
# Vulkan device of CI, cuts every loop short once a launch has run 65,535 loop iterations
# (`devices.loop_capped`), and desktop GPU drivers stop long dispatches (watchdogs).
MULTI_STEP_BACKENDS = ("cpu", "cuda")


class DeviceBatch(KernelBuffers):
    """Device state of one batch of episodes in one world, advanced in chunks of env steps.

    A batch shares its world's static topology, so every instance is in the same world:
    instances in different worlds are different batches.
    """

    def __init__(self, batch: RobotBatch, world: World, precision: str, arch: str = "cpu",
                 lazy_deck: bool = True, physics: PhysicsConfig = EVOGYM_PHYSICS):
        if not isinstance(world, World):
            raise TypeError(f"a batch simulates one World, got {type(world).__name__}")
        self.batch = batch
        self.world = world
        self.precision = precision
        self.arch = arch
        # a loop-capped device launches an env step in parts; recording the lazy deck there
        # (hundreds of steps of the whole movable world) would cost more than it saves
        self.lazy_deck = lazy_deck and not loop_capped(arch)
        self.substeps_per_launch = physics.substeps  # there: halved while a part does not run whole
        self._state_twins = {}  # there: copies of the state a part's launch writes (`_copy_state`)
        self.physics = physics
        self.real_np = np.float64 if precision == "f64" else np.float32
        self.real_torch = torch.float64 if precision == "f64" else torch.float32
        self.terrain: TerrainArrays = pack_terrain(world, batch.pos0.shape[1])
        self.advance_kernel = None  # chosen per run (with or without read-back and task rewards)
        self.deck = None  # the recorded deck (`deck_recording.SharedDeck`) a lazy run follows
        self.deck_mode = DECK.eager
        self.eager_reruns = 0  # instances re-run with the whole deck (lazy assumption failed)
        self._snapshot_buffer = None  # (point state, host (pos, vel) array, its prepared copy launch), on first use
        self._pack_topology()

    @classmethod
    def from_bodies(cls, bodies, world: World, connections=None, robot_origin: tuple[int, int] | None = None,
                    precision: str = "f64", arch: str = "cpu", lazy_deck: bool = True,
                    physics: PhysicsConfig = EVOGYM_PHYSICS) -> "DeviceBatch":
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
        return cls(pack_robots(robots), world, precision, ensure_runtime(arch, precision), lazy_deck, physics)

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
        self.robot_ints, robot_off, self.robot_int_stride = pool_tables(
            {"count": b.count, "edges": b.edge, "cells": b.cell, "lists": b.lists, "controls": b.ctrl},
            ROBOT_INT_TABLES, True, np.int32)
        self.world_ints, world_off, _ = pool_tables(
            {"count": t.count, "edges": t.edge, "cells": t.cell, "fixed": t.fixed, "dynamic": t.dynamic,
             "groups": t.groups, "point_group": t.point_group, "objects": t.objects}, WORLD_INT_TABLES, False,
            np.int32)
        self.robot_reals, robot_real_off, self.robot_real_stride = pool_tables(
            {"edge_params": b.edgef, "initial_positions": b.pos0}, ROBOT_REAL_TABLES, True, self.real_np)
        self.world_reals, world_real_off, _ = pool_tables(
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

    def run(self, steps: int, plan: ControllerPlan, chunk: int | None = None, on_chunk=None,
            deck_mode: int = DECK.eager, trace=None, goal_x: float | None = None, readback: bool = False,
            task: TaskRules | None = None):
        """Reset, then advance `steps` env steps in kernel calls of `chunk` steps each, the
        movable world as `deck_mode` says (`BatchSimulation.run` chooses it).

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
        self._readback = readback
        self._allocate(steps, plan, deck_mode, trace, goal_x, readback, task)
        chunk = chunk or (steps if self.arch in MULTI_STEP_BACKENDS else 1)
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

    def terrain_coupling(self) -> tuple[tuple[int, int], ...]:
        """The movable groups merged in this batch's packing (`use_coupled_groups`)."""
        return getattr(self, "_coupled", ())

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


__all__ = ["DeviceBatch"]
