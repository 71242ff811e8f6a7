"""A batched gymnasium `VectorEnv` over one EvoGym task: every environment advances in one
kernel call per step, and observations, rewards and flags are computed for all of them at once.

Semantics follow gymnasium 1.x (by default next-step autoreset: an environment that terminated
or was truncated is reset by the following `step`, which returns its first observation with
reward 0; with ``autoreset_mode="same_step"`` it is reset within the step that ended it, which
returns its first observation, with the last one in ``infos["final_obs"]`` where
``infos["_final_obs"]`` is set, as stable-baselines3's VecEnv expects, see `gym.sb3`) and
EvoGym 2.0.0 (action limits, observations, rewards, termination, episode limits). Robots
may differ per environment (`bodies=[...]`): observation and action vectors are then padded to
the largest, and ``infos["observation_mask"]`` / ``infos["action_mask"]`` say which entries are
real (padded actions are ignored, padded observation entries are 0).
"""
from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..controllers.constants import MAX_MULTIPLIER, MIN_MULTIPLIER
from ..envs.bodies import validate_bodies
from ..envs.tasks import Snapshot, StepView, Task
from ..envs.tasks.registry import get_task
from ..envs.task_worlds import task_info
from ..envs.voxel_object import build_voxel_object
from ..envs.worlds import task_world_model
from ..kernels.batch import pack_robots
from ..kernels.layout import INSTANCE
from ..kernels.runtime import PRECISIONS, ensure_runtime
from ..kernels.simulation import BatchSimulation
from ..physics_config import EVOGYM_PHYSICS, PhysicsConfig
from .rendering import RENDER_MODES, check_render_mode, render_frame


class VoxelVectorEnv(VectorEnv):
    """`num_envs` environments of one EvoGym task, simulated as one batch.

    Args: task_id (an EvoGym id such as "Walker-v0"); num_envs; body (one body for all) or
    bodies (one per environment); connections (None, one (2, k) array for all, or one per
    body); render_mode (None, "rgb_array" or "img": frames of environment 0, drawn headless);
    arch ("auto", "cpu", "cuda"); precision ("f64" or "f32"); max_episode_steps (default the
    task's EvoGym limit); physics (a PhysicsConfig); as_torch (return torch tensors);
    autoreset_mode ("next_step", the default, or "same_step").
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": list(RENDER_MODES)}

    def __init__(self, task_id: str, num_envs: int = 1, body=None, bodies=None, connections=None,
                 render_mode: str | None = None, arch: str = "auto", precision: str = "f64",
                 max_episode_steps: int | None = None, physics: PhysicsConfig = EVOGYM_PHYSICS,
                 as_torch: bool = False, catcher_offsets=None, autoreset_mode: str | AutoresetMode = "next_step"):
        # a registered task by id, or a Task given directly (its task_id places the world)
        self.task = task_id if isinstance(task_id, Task) else get_task(task_id)
        task_id = self.task.task_id
        info = task_info(task_id)
        if (body is None) == (bodies is None):
            raise ValueError("give either body= (every environment) or bodies= (one per environment)")
        if bodies is None:
            bodies = [body] * int(num_envs)
        elif len(bodies) != int(num_envs):
            raise ValueError(f"bodies has {len(bodies)} entries for num_envs={num_envs}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        check_render_mode(render_mode)
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}: expected 'f64' or 'f32'")
        bodies = validate_bodies(bodies)
        if connections is None or (isinstance(connections, np.ndarray) and connections.ndim == 2):
            connections = [connections] * len(bodies)
        elif isinstance(connections, np.ndarray) and connections.ndim == 3:
            connections = list(connections)
        if not isinstance(connections, (list, tuple)) or len(connections) != len(bodies):
            got = f"{len(connections)} entries" if isinstance(connections, (list, tuple)) else type(connections).__name__
            raise ValueError(f"connections must be None, one (2, k) array or one entry per body, got {got}")
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        mode = modes.get(autoreset_mode, autoreset_mode)
        if mode not in modes.values():
            raise ValueError(f"autoreset_mode {autoreset_mode!r} is not offered: expected 'next_step' or 'same_step'")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.num_envs = len(bodies)
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps or info.max_episode_steps)
        self.as_torch = as_torch
        self._arch, self._precision, self._physics = ensure_runtime(arch), precision, physics
        # Catcher-v0 redraws where its package and pegs stand at every reset, which changes the
        # world: each of its environments is then a batch of its own, rebuilt at its resets.
        # Every other task runs all environments as one batch (one kernel call per step).
        self._world_per_env = task_id == "Catcher-v0" and catcher_offsets is None
        world = task_world_model(task_id, catcher_offsets)
        self._task_id = task_id
        self._robots = [build_voxel_object(b, world.robot_origin, connections=c) for b, c in zip(bodies, connections)]
        self.batch = pack_robots(self._robots)
        self._robot_points = np.array([r.n_points for r in self._robots])
        self._n_actuators = self.batch.n_actuators.astype(int)
        A, P = int(self._n_actuators.max()), int(self._robot_points.max())
        D = max(self.task.observation_size(int(n), int(a)) for n, a in zip(self._robot_points, self._n_actuators))
        self.single_action_space = gym.spaces.Box(MIN_MULTIPLIER, MAX_MULTIPLIER, shape=(A,), dtype=np.float64)
        self.single_observation_space = gym.spaces.Box(-100.0, 100.0, shape=(D,), dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._action_mask = np.arange(A)[None, :] < self._n_actuators[:, None]
        self._robot_pad = np.arange(P)[None, :] >= self._robot_points[:, None]
        self._object_points = {"robot": P, **{o.name: hi - lo for o, (lo, hi) in zip(world.objects, world.point_ranges)}}
        self._parts: list[tuple[BatchSimulation, np.ndarray]] = []
        self._static = None  # objects that never move: name -> their (pos, vel), filled once
        if not self._world_per_env:
            self._parts = [(self._simulation(world, np.arange(self.num_envs)), np.arange(self.num_envs))]
        self._rng = np.random.default_rng()
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    def _simulation(self, world, idx: np.ndarray) -> BatchSimulation:
        batch = self.batch if len(idx) == self.num_envs else pack_robots([self._robots[i] for i in idx])
        return BatchSimulation(batch, world, self._precision, self._arch, lazy_deck=False, physics=self._physics)

    def _catcher_world(self, i: int):
        dx, dy = self._state["offsets"][i]
        return task_world_model(self._task_id, (int(dx), int(dy)))

    # --- snapshots -------------------------------------------------------------------------
    @property
    def sim(self) -> BatchSimulation:
        """The simulation holding environment 0."""
        return self._parts[self._part_of(0)][0]

    def _part_of(self, i: int) -> int:
        return next(k for k, (_, idx) in enumerate(self._parts) if i in idx)

    def _snapshot(self) -> Snapshot:
        """Every object's points now, one compact host copy per batch. Objects whose points
        are all fixed are read once (their cached arrays are shared between snapshots)."""
        N = self.num_envs
        if self._static is None:
            self._static = {}
            sim = self._parts[0][0]
            for o, (lo, hi) in zip(sim.world.objects, sim.world.point_ranges) if not self._world_per_env else ():
                if sim.world.terrain.fixed[lo:hi].all():
                    p = np.broadcast_to(sim.world.terrain.positions[lo:hi], (N, hi - lo, 2))
                    self._static[o.name] = (p, np.zeros_like(p))
        pos = {k: np.full((N, n, 2), np.nan) for k, n in self._object_points.items() if k not in self._static}
        vel = {k: np.full((N, n, 2), np.nan) for k, n in self._object_points.items() if k not in self._static}
        for sim, idx in self._parts:
            state = sim.point_state()  # (n, 2, points, 2)
            PR = sim.batch.pos0.shape[1]
            P = min(PR, self._object_points["robot"])
            pos["robot"][idx, :P], vel["robot"][idx, :P] = state[:, 0, :P], state[:, 1, :P]
            for o, (lo, hi) in zip(sim.world.objects, sim.world.point_ranges):
                if o.name not in self._static:
                    pos[o.name][idx], vel[o.name][idx] = state[:, 0, PR + lo:PR + hi], state[:, 1, PR + lo:PR + hi]
        pad = self._robot_pad[:, :, None]
        pos["robot"][np.broadcast_to(pad, pos["robot"].shape)] = np.nan
        vel["robot"][np.broadcast_to(pad, vel["robot"].shape)] = np.nan
        for k, (p, v) in self._static.items():
            pos[k], vel[k] = p, v
        return Snapshot(pos, vel)

    def _instance_field(self, field: int) -> np.ndarray:
        out = np.zeros(self.num_envs, dtype=np.int64)
        for sim, idx in self._parts:
            out[idx] = sim.istate[:, field]
        return out

    def _select(self, mask: np.ndarray, a: Snapshot, b: Snapshot) -> Snapshot:
        """Per environment: a where mask, else b (objects that never move are shared)."""
        if not mask.any():
            return b
        m = mask[:, None, None]
        static = self._static or {}
        return Snapshot({k: a.pos[k] if k in static else np.where(m, a.pos[k], b.pos[k]) for k in a.pos},
                        {k: a.vel[k] if k in static else np.where(m, a.vel[k], b.vel[k]) for k in a.vel})

    def _view(self, before, after, unstable) -> StepView:
        return StepView(before=before, after=after, initial=self._initial, robot_points=self._robot_points,
                        time=self._instance_field(INSTANCE.t), unstable=unstable, state=self._state)

    def _out(self, x):
        if self.as_torch:
            import torch

            return torch.as_tensor(x)
        return x

    # --- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every environment (`seed` seeds the tasks' own generator)."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._state = self.task.init_state(self._rng, self.num_envs) if self.task.init_state else {}
        if self._world_per_env:
            self._parts = [(self._simulation(self._catcher_world(i), np.array([i])), np.array([i]))
                           for i in range(self.num_envs)]
        for sim, _ in self._parts:
            sim.start(self.max_episode_steps)
        self._started = True
        self._initial = self._snapshot()
        self._before = self._initial
        self._needs_reset[:] = False
        obs = self.task.observe(self._view(self._initial, self._initial, np.zeros(self.num_envs, dtype=bool)))
        return self._out(obs.values), {"observation_mask": obs.valid, "action_mask": self._action_mask.copy()}

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape} (num_envs, this env's actuators), "
                             f"got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            raise ValueError("actions contain NaN or infinite values")
        resetting = self._needs_reset.copy()
        self._draw_new_episodes(resetting)
        # (the kernel clips the multipliers to [0.6, 1.6], as EvoGym's step does)
        for k, (sim, idx) in enumerate(self._parts):
            if self._world_per_env and resetting[idx[0]]:  # a new placement: a new batch
                self._new_placement(k)
            else:
                sim.step(actions[idx, :sim.batch.n_actuators.max()], reset=resetting[idx])
        now = self._snapshot()
        unstable = (self._instance_field(INSTANCE.unstable) != 0) & ~resetting
        after = self._select(unstable, self._before, now)  # EvoGym keeps its last snapshot
        if resetting.any():
            self._initial = self._select(resetting, now, self._initial)
        view = self._view(self._before, after, unstable)
        obs = self.task.observe(view)
        reward, terminated = self.task.outcome(view)
        reward = np.where(resetting, 0.0, reward)
        terminated = np.where(resetting, False, terminated).astype(bool)
        if resetting.any():  # their first observation
            reset_obs = self.task.observe(self._view(self._initial, self._initial, np.zeros_like(unstable)))
            obs = type(obs)(np.where(resetting[:, None], reset_obs.values, obs.values),
                            np.where(resetting[:, None], reset_obs.valid, obs.valid))
        truncated = (view.time >= self.max_episode_steps) & ~terminated & ~resetting
        self._needs_reset = terminated | truncated
        self._before = after
        infos = {"observation_mask": obs.valid, "action_mask": self._action_mask.copy()}
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and self._needs_reset.any():
            ended = self._needs_reset.copy()
            infos["final_obs"], infos["_final_obs"] = self._out(obs.values.copy()), ended
            obs = self._reset_now(ended, obs)
            infos["observation_mask"] = obs.valid
        return (self._out(obs.values), self._out(reward.astype(np.float64)), self._out(terminated),
                self._out(truncated), infos)

    def _draw_new_episodes(self, mask: np.ndarray) -> None:
        """The task's draws (Catcher's placement, BidirectionalWalker's goals) for new episodes."""
        if mask.any() and self.task.init_state:
            fresh = self.task.init_state(self._rng, self.num_envs)
            for k, v in fresh.items():
                self._state[k][mask] = v[mask]

    def _new_placement(self, k: int) -> None:
        """Catcher-v0: part k's environment in a new world (its new draw), as a new batch."""
        idx = self._parts[k][1]
        sim = self._simulation(self._catcher_world(int(idx[0])), idx)
        sim.start(self.max_episode_steps)
        self._parts[k] = (sim, idx)

    def _reset_now(self, mask: np.ndarray, obs):
        """Same-step autoreset: reset the environments in `mask` now (one kernel call, no step
        for the others) and return `obs` with their first observations in place."""
        self._draw_new_episodes(mask)
        for k, (sim, idx) in enumerate(self._parts):
            if not mask[idx].any():
                continue
            if self._world_per_env:
                self._new_placement(k)
            else:
                sim.reset_instances(mask[idx])
        now = self._snapshot()
        self._initial = self._select(mask, now, self._initial)
        self._before = self._select(mask, now, self._before)
        self._needs_reset[:] = False
        first = self.task.observe(self._view(self._initial, self._initial, np.zeros(self.num_envs, dtype=bool)))
        return type(obs)(np.where(mask[:, None], first.values, obs.values),
                         np.where(mask[:, None], first.valid, obs.valid))

    def render(self):
        if self.render_mode is None:
            return None
        return render_frame(self.sim, int(np.flatnonzero(self._parts[self._part_of(0)][1] == 0)[0]),
                            mode=self.render_mode)

    def close_extras(self, **kwargs):
        self._started = False
