"""The NumPy reference of the gymnasium environments: the same episodes, with observations,
rewards and terminations computed on the host from every object's points after each env step
by the NumPy task definitions (`reference.tasks`), as `VoxelVectorEnv` did before the kernel
computed them. The kernel's outputs are checked against this, step by step, on every task.

Physics come from the same kernel (a `BatchSimulation` without the task), so a difference is
one of the task's definitions. Catcher-v0's environments each run in a world of their own,
built at their drawn offsets, rebuilt at their resets: the reference for the one batch with
per-instance placements.
"""
from __future__ import annotations

import numpy as np

from taichi_vox.envs.task_worlds import task_info
from taichi_vox.envs.worlds import task_world_model
from taichi_vox.kernels.simulation import BatchSimulation
from taichi_vox.physics_config import EVOGYM_PHYSICS

from .tasks import Snapshot, StepView, reference_task


class HostVectorEnv:
    """`num_envs` environments of one task, next-step autoreset, NumPy task functions."""

    def __init__(self, task_id: str, bodies, max_episode_steps: int | None = None, precision: str = "f64",
                 catcher_offsets=None, physics=EVOGYM_PHYSICS, task=None):
        self.task = reference_task(task_id) if task is None else task  # (a ReferenceTask of its own)
        self.task_id = task_id
        self.num_envs = len(bodies)
        self.bodies = list(bodies)
        self.max_episode_steps = int(max_episode_steps or task_info(task_id).max_episode_steps)
        self._precision, self._physics = precision, physics
        self._world_per_env = task_id == "Catcher-v0" and catcher_offsets is None
        world = task_world_model(task_id, catcher_offsets)
        probe = self._simulation(world, np.arange(self.num_envs))
        self._robot_points = probe.robot_points()
        self._n_actuators = probe.robot_actuators()
        P = int(self._robot_points.max())
        self._robot_pad = np.arange(P)[None, :] >= self._robot_points[:, None]
        self._object_points = {"robot": P, **{o.name: hi - lo for o, (lo, hi) in zip(world.objects, world.point_ranges)}}
        self._parts = [] if self._world_per_env else [(probe, np.arange(self.num_envs))]
        self._rng = np.random.default_rng()
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)

    def _simulation(self, world, idx) -> BatchSimulation:
        return BatchSimulation.from_bodies([self.bodies[i] for i in idx], world, precision=self._precision,
                                           arch="cpu", lazy_deck=False, physics=self._physics)

    def _catcher_world(self, i: int):
        dx, dy = self._state["offsets"][i]
        return task_world_model(self.task_id, (int(dx), int(dy)))

    def _snapshot(self) -> Snapshot:
        N = self.num_envs
        pos = {k: np.full((N, n, 2), np.nan) for k, n in self._object_points.items()}
        vel = {k: np.full((N, n, 2), np.nan) for k, n in self._object_points.items()}
        for sim, idx in self._parts:
            state = sim.point_state()
            PR = sim.batch.pos0.shape[1]
            P = min(PR, self._object_points["robot"])
            pos["robot"][idx, :P], vel["robot"][idx, :P] = state[:, 0, :P], state[:, 1, :P]
            for o, (lo, hi) in zip(sim.world.objects, sim.world.point_ranges):
                pos[o.name][idx], vel[o.name][idx] = state[:, 0, PR + lo:PR + hi], state[:, 1, PR + lo:PR + hi]
        pad = np.broadcast_to(self._robot_pad[:, :, None], pos["robot"].shape)
        pos["robot"][pad] = np.nan
        vel["robot"][pad] = np.nan
        return Snapshot(pos, vel)

    def _time(self) -> np.ndarray:
        out = np.zeros(self.num_envs, dtype=np.int64)
        for sim, idx in self._parts:
            out[idx] = sim.time()
        return out

    def _unstable(self) -> np.ndarray:
        out = np.zeros(self.num_envs, dtype=bool)
        for sim, idx in self._parts:
            out[idx] = sim.unstable()
        return out

    @staticmethod
    def _select(mask, a: Snapshot, b: Snapshot) -> Snapshot:
        m = mask[:, None, None]
        return Snapshot({k: np.where(m, a.pos[k], b.pos[k]) for k in a.pos},
                        {k: np.where(m, a.vel[k], b.vel[k]) for k in a.vel})

    def _view(self, before, after, unstable) -> StepView:
        return StepView(before=before, after=after, initial=self._initial, robot_points=self._robot_points,
                        time=self._time(), unstable=unstable, state=self._state)

    def reset(self, seed: int | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._state = self.task.init_state(self._rng, self.num_envs) if self.task.init_state else {}
        if self._world_per_env:
            self._parts = [(self._simulation(self._catcher_world(i), np.array([i])), np.array([i]))
                           for i in range(self.num_envs)]
        for sim, _ in self._parts:
            sim.start(self.max_episode_steps, readback=True)  # (the gymnasium's kernel variant: one load)
        self._initial = self._snapshot()
        self._before = self._initial
        self._needs_reset[:] = False
        zero = np.zeros(self.num_envs, dtype=bool)
        obs = self.task.observe(self._view(self._initial, self._initial, zero))
        return obs.values, obs.valid

    def step(self, actions: np.ndarray):
        resetting = self._needs_reset.copy()
        if resetting.any() and self.task.init_state:
            fresh = self.task.init_state(self._rng, self.num_envs)
            for k, v in fresh.items():
                self._state[k][resetting] = v[resetting]
        for k, (sim, idx) in enumerate(self._parts):
            if self._world_per_env and resetting[idx[0]]:
                sim = self._simulation(self._catcher_world(int(idx[0])), idx)
                sim.start(self.max_episode_steps, readback=True)
                self._parts[k] = (sim, idx)
            else:
                sim.step(np.clip(actions[idx, :int(self._n_actuators[idx].max())], 0.6, 1.6), reset=resetting[idx])
        now = self._snapshot()
        unstable = self._unstable() & ~resetting
        after = self._select(unstable, self._before, now)
        if resetting.any():
            self._initial = self._select(resetting, now, self._initial)
        view = self._view(self._before, after, unstable)
        obs = self.task.observe(view)
        reward, terminated = self.task.outcome(view)
        reward = np.where(resetting, 0.0, reward)
        terminated = np.where(resetting, False, terminated).astype(bool)
        values, valid = obs.values, obs.valid
        if resetting.any():
            first = self.task.observe(self._view(self._initial, self._initial, np.zeros_like(unstable)))
            values = np.where(resetting[:, None], first.values, values)
            valid = np.where(resetting[:, None], first.valid, valid)
        truncated = (view.time >= self.max_episode_steps) & ~terminated & ~resetting
        self._needs_reset = terminated | truncated
        self._before = after
        return values, valid, reward, terminated, truncated

    def sensor_ties(self) -> np.ndarray:
        """(N,) bool: the robot's COM x (voxels, EvoGym's sensing frame) now sits within 1e-9 of a
        voxel edge of the terrain's lattice, where EvoGym's floor / ceiling columns flip for a
        last-bit change of the COM (the kernel and the reference round it differently there)."""
        robot = self._before.pos["robot"] / 0.1
        cx = np.nanmean(robot[..., 0], axis=1)
        return np.abs(np.abs(cx - np.floor(cx)) - 0.5) < 1e-9
