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

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..controllers.constants import MAX_MULTIPLIER, MIN_MULTIPLIER
from ..envs.bodies import validate_bodies
from ..envs.tasks import Task
from ..envs.tasks.registry import get_task
from ..envs.task_worlds import task_info
from ..envs.worlds import task_world_model
from ..kernels.rewards import compile_rule
from ..kernels.runtime import PRECISIONS, ensure_runtime
from ..kernels.simulation import BatchSimulation
from ..physics_config import EVOGYM_PHYSICS, PhysicsConfig
from .rendering import RENDER_MODES, check_render_mode, render_frame



def checked_step_actions(actions, shape: tuple, started: bool, axes: str) -> np.ndarray:
    """A VectorEnv's step actions as float64 of the action space's `shape` (its `axes` named in
    the one-line error), after a reset: the check every batched env of the package makes."""
    if not started:
        raise RuntimeError("call reset() before step()")
    actions = np.asarray(actions, dtype=np.float64)
    if actions.shape != shape:
        raise ValueError(f"actions must have shape {shape} ({axes}), got {actions.shape}")
    return actions

class VoxelVectorEnv(VectorEnv):
    """`num_envs` environments of one EvoGym task, simulated as one batch.

    Args: task_id (an EvoGym id such as "Walker-v0"); num_envs; body (one body for all) or
    bodies (one per environment); connections (None, one (2, k) array for all, or one per
    body); render_mode (None, "rgb_array" or "img": frames of environment 0, drawn headless);
    arch (`kernels.devices.ARCHES`: auto, cpu, cuda, vulkan, metal, gpu); precision ("f64" or
    "f32"); max_episode_steps (default the task's EvoGym limit); physics (a PhysicsConfig);
    as_torch (return torch tensors: on CUDA they are the kernel's own output rows on the device,
    never through the host; on Vulkan and Metal they are CPU tensors, copied from the device); autoreset_mode ("next_step", the default, or "same_step"); catcher_offsets
    (Catcher-v0: one fixed (dx, dy) for every episode instead of EvoGym's draw per episode).

    A `step` is one kernel call, which steps every environment (or resets those whose episode
    ended) and writes their observations, rewards and flags (`kernels.observations`,
    `kernels.rewards`), then one copy of those rows. Random starts (Catcher-v0's package and
    pegs, BidirectionalWalker-v0's goals) are drawn per environment from the generator that
    `reset(seed=)` seeds; Catcher's environments share one batch through the world's
    placements (`envs.worlds.catcher_placements_world`).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": list(RENDER_MODES)}

    def __init__(self, task_id: str, num_envs: int = 1, body=None, bodies=None, connections=None,
                 render_mode: str | None = None, arch: str = "auto", precision: str = "f64",
                 max_episode_steps: int | None = None, physics: PhysicsConfig = EVOGYM_PHYSICS,
                 as_torch: bool = False, catcher_offsets=None, autoreset_mode: str | AutoresetMode = "next_step"):
        # a registered task by id, or a Task given directly (placed by its own world, or, without
        # one, by the registered task of its id)
        self.task = task_id if isinstance(task_id, Task) else get_task(task_id)
        task_id = self.task.task_id
        info = task_info(self.task)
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
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        mode = modes.get(autoreset_mode, autoreset_mode)
        if mode not in modes.values():
            raise ValueError(f"autoreset_mode {autoreset_mode!r} is not offered: expected 'next_step' or 'same_step'")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.num_envs = len(bodies)
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps or info.max_episode_steps)
        self.as_torch = as_torch
        arch = ensure_runtime(arch, precision)
        world = task_world_model(self.task, catcher_offsets)  # Catcher-v0 without offsets: every placement
        self.sim = BatchSimulation.from_bodies(bodies, world, connections=connections, precision=precision,
                                               arch=arch, physics=physics)  # a lazy deck: bit for bit the whole one
        self._rules = compile_rule(task_id, self.task.rule, self.task.observation)
        self.sim.start(self.max_episode_steps, task=self._rules, out_torch=as_torch)
        n_points, n_actuators = self.sim.robot_points(), self.sim.robot_actuators()
        A, D = int(n_actuators.max()), self.sim.obs_width
        sizes = np.array([sum(p.size(n) for p in self.task.observation) for n in n_points])
        self.single_action_space = gym.spaces.Box(MIN_MULTIPLIER, MAX_MULTIPLIER, shape=(A,), dtype=np.float64)
        self.single_observation_space = gym.spaces.Box(-100.0, 100.0, shape=(D,), dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._action_mask = np.arange(A)[None, :] < n_actuators[:, None]
        self._observation_mask = np.arange(D)[None, :] < sizes[:, None]
        # the task's random starts: Catcher-v0's offsets -> the world's placements, goals
        self._placed = world.placements is not None
        if self._placed:
            keys = np.array(world.placement_keys)
            self._key_lo = keys.min(axis=0)
            self._placement_of = np.full(tuple(keys.max(axis=0) - self._key_lo + 1), -1)
            self._placement_of[tuple((keys - self._key_lo).T)] = np.arange(len(keys))
        self._rng = np.random.default_rng()
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    # --- named readers ---------------------------------------------------------------------
    def _out(self, x):
        if self.as_torch:
            import torch

            return torch.as_tensor(x)
        return x

    def _copy_out(self):
        """One copy of the kernel's output rows: (observations, rewards, terminated, truncated)."""
        rows = self.sim.step_out.clone() if self.as_torch else self.sim.step_out.astype(np.float64)
        D = self.sim.obs_width
        return rows[:, :D], rows[:, D], rows[:, D + 1] != 0, rows[:, D + 2] != 0

    def _infos(self) -> dict:
        return {"observation_mask": self._observation_mask.copy(), "action_mask": self._action_mask.copy()}

    # --- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every environment (`seed` seeds the tasks' own generator)."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        every = np.ones(self.num_envs, dtype=bool)
        self._state = {}
        self._draw_new_episodes(every, fresh_state=True)
        self.sim.reset_instances(every)
        self._started = True
        self._needs_reset[:] = False
        obs = self._copy_out()[0]
        return obs, self._infos()

    def step(self, actions):
        actions = checked_step_actions(actions, self.action_space.shape, self._started,
                                       "num_envs, this env's actuators")
        if not np.isfinite(actions).all():
            raise ValueError("actions contain NaN or infinite values")
        resetting = self._needs_reset
        if resetting.any():
            self._draw_new_episodes(resetting)
        # (the kernel clips the multipliers to [0.6, 1.6], as EvoGym's step does; resetting
        # environments are reset instead of stepped: their row is their first observation)
        self.sim.step(actions, reset=resetting)
        obs, reward, terminated, truncated = self._copy_out()
        self._needs_reset = terminated | truncated
        if self.as_torch:
            self._needs_reset = self._needs_reset.cpu().numpy()
        infos = self._infos()
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and self._needs_reset.any():
            ended = self._needs_reset.copy()
            infos["final_obs"], infos["_final_obs"] = obs, ended
            obs = self._reset_now(ended)
        return obs, reward, terminated, truncated, infos

    def _draw_new_episodes(self, mask: np.ndarray, fresh_state: bool = False) -> None:
        """The task's draws for new episodes of the environments in `mask` (Catcher-v0's
        placement, BidirectionalWalker-v0's goals), handed to the kernel for their reset."""
        if not self.task.init_state:
            return
        fresh = self.task.init_state(self._rng, self.num_envs)
        if fresh_state:
            self._state = fresh
        else:
            for k, v in fresh.items():
                self._state[k][mask] = v[mask]
        if self._placed and "offsets" in fresh:
            index = self._placement_of[tuple((fresh["offsets"] - self._key_lo).T)]
            self.sim.set_placements(mask, index)
        if "goals" in fresh:
            self.sim.set_goals(mask, fresh["n_goals"], fresh["goals"])

    def _reset_now(self, mask: np.ndarray):
        """Same-step autoreset: reset the environments in `mask` now (one kernel call, no step
        for the others) and return the observations with their first ones in place."""
        self._draw_new_episodes(mask)
        self.sim.reset_instances(mask)
        self._needs_reset[:] = False
        return self._copy_out()[0]

    def render(self):
        if self.render_mode is None:
            return None
        return render_frame(self.sim, 0, mode=self.render_mode)

    def close_extras(self, **kwargs):
        self._started = False
