"""A batched gymnasium `VectorEnv` over one EvoGym task: every environment advances in one
kernel call per step, and observations, rewards and flags are computed for all of them at once.

Semantics follow gymnasium 1.x (next-step autoreset: an environment that terminated or was
truncated is reset by the following `step`, which returns its first observation with reward 0)
and EvoGym 2.0.0 (action limits, observations, rewards, termination, episode limits). Robots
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
from .rendering import RENDER_MODES, render_frame


class VoxelVectorEnv(VectorEnv):
    """`num_envs` environments of one EvoGym task, simulated as one batch.

    Args: task_id (an EvoGym id such as "Walker-v0"); num_envs; body (one body for all) or
    bodies (one per environment); connections (None, one (2, k) array for all, or one per
    body); render_mode (None, "rgb_array" or "img": frames of environment 0, drawn headless);
    arch ("auto", "cpu", "cuda"); precision ("f64" or "f32"); max_episode_steps (default the
    task's EvoGym limit); physics (a PhysicsConfig); as_torch (return torch tensors).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": list(RENDER_MODES)}

    def __init__(self, task_id: str, num_envs: int = 1, body=None, bodies=None, connections=None,
                 render_mode: str | None = None, arch: str = "auto", precision: str = "f64",
                 max_episode_steps: int | None = None, physics: PhysicsConfig = EVOGYM_PHYSICS,
                 as_torch: bool = False, catcher_offsets=None):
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
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}: expected one of {RENDER_MODES} or None")
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}: expected 'f64' or 'f32'")
        bodies = validate_bodies(bodies)
        if connections is None or (isinstance(connections, np.ndarray) and connections.ndim == 2):
            connections = [connections] * len(bodies)
        if len(connections) != len(bodies):
            raise ValueError(f"connections must be one (2, k) array or one entry per body, got {len(connections)}")
        self.num_envs = len(bodies)
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps or info.max_episode_steps)
        self.as_torch = as_torch
        self._catcher_offsets = catcher_offsets
        world = task_world_model(task_id, catcher_offsets)
        robots = [build_voxel_object(b, world.robot_origin, connections=c) for b, c in zip(bodies, connections)]
        self._bodies = bodies
        self.batch = pack_robots(robots)
        self.sim = BatchSimulation(self.batch, world, precision, ensure_runtime(arch), lazy_deck=False,
                                   physics=physics)
        self._robot_points = np.array([r.n_points for r in robots])
        self._n_actuators = self.batch.n_actuators.astype(int)
        A, P = int(self._n_actuators.max()), int(self._robot_points.max())
        D = max(self.task.observation_size(int(n), int(a)) for n, a in zip(self._robot_points, self._n_actuators))
        self.single_action_space = gym.spaces.Box(MIN_MULTIPLIER, MAX_MULTIPLIER, shape=(A,), dtype=np.float64)
        self.single_observation_space = gym.spaces.Box(-100.0, 100.0, shape=(D,), dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._action_mask = np.arange(A)[None, :] < self._n_actuators[:, None]
        PR = self.batch.pos0.shape[1]
        self._slices = {"robot": slice(0, P)}
        for o, (lo, hi) in zip(world.objects, world.point_ranges):
            self._slices[o.name] = slice(PR + lo, PR + hi)
        self._robot_pad = np.arange(P)[None, :] >= self._robot_points[:, None]
        self._rng = np.random.default_rng()
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    # --- snapshots -------------------------------------------------------------------------
    def _snapshot(self) -> Snapshot:
        state = self.sim.point_state()  # (N, 2, points, 2): one host copy per step
        pos, vel = {}, {}
        for name, sl in self._slices.items():
            pos[name] = state[:, 0, sl]
            vel[name] = state[:, 1, sl]
        pos["robot"] = np.where(self._robot_pad[:, :, None], np.nan, pos["robot"])
        vel["robot"] = np.where(self._robot_pad[:, :, None], np.nan, vel["robot"])
        return Snapshot(pos, vel)

    @staticmethod
    def _select(mask: np.ndarray, a: Snapshot, b: Snapshot) -> Snapshot:
        """Per environment: a where mask, else b."""
        m = mask[:, None, None]
        return Snapshot({k: np.where(m, a.pos[k], b.pos[k]) for k in a.pos},
                        {k: np.where(m, a.vel[k], b.vel[k]) for k in a.vel})

    def _view(self, before, after, unstable) -> StepView:
        return StepView(before=before, after=after, initial=self._initial, robot_points=self._robot_points,
                        time=self.sim.istate[:, INSTANCE.t].astype(np.int64), unstable=unstable, state=self._state)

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
        self.sim.start(self.max_episode_steps)
        self._started = True
        self._initial = self._snapshot()
        self._state = self.task.init_state(self._rng, self.num_envs) if self.task.init_state else {}
        self._before = self._initial
        self._needs_reset[:] = False
        obs = self.task.observe(self._view(self._initial, self._initial, np.zeros(self.num_envs, dtype=bool)))
        return self._out(obs.values), {"observation_mask": obs.valid, "action_mask": self._action_mask}

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            raise ValueError("actions contain NaN or infinite values")
        resetting = self._needs_reset.copy()
        self.sim.step(np.clip(actions, MIN_MULTIPLIER, MAX_MULTIPLIER), reset=resetting)
        now = self._snapshot()
        unstable = (self.sim.istate[:, INSTANCE.unstable] != 0) & ~resetting
        after = self._select(unstable, self._before, now)  # EvoGym keeps its last snapshot
        if resetting.any():
            fresh = self.task.init_state(self._rng, self.num_envs) if self.task.init_state else {}
            for k, v in fresh.items():
                self._state[k][resetting] = v[resetting]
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
        infos = {"observation_mask": obs.valid, "action_mask": self._action_mask}
        return (self._out(obs.values), self._out(reward.astype(np.float64)), self._out(terminated),
                self._out(truncated), infos)

    def render(self):
        if self.render_mode is None:
            return None
        return render_frame(self.sim, 0, self._slices, mode=self.render_mode)

    def close_extras(self, **kwargs):
        self._started = False
