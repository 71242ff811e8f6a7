"""`EvoTaskVectorEnv`: a gymnasium `VectorEnv` from a batched custom task.

A batched task is an `EvoGymBase` subclass built with ``num_envs=N`` whose `step` takes
(N, actuators) and returns (obs (N, D), reward (N,), terminated (N,), truncated (N,), info),
and whose `reset` returns (obs (N, D), info), computing every env's observation (see
``examples/simple_env.py``). Each vector `step` is one kernel call for all N envs; the envs
that ended are then reset in the same step (gymnasium's ``same_step`` autoreset: their first
observation is returned, the last one in ``infos["final_obs"]`` where ``infos["_final_obs"]``
is set), one more kernel call on such steps. `max_episode_steps` truncates an episode as
gymnasium's TimeLimit would.

Register one for ``gymnasium.make_vec`` with ``vector_entry_point=functools.partial(
EvoTaskVectorEnv, TaskClass)`` (see the example).
"""
from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..gym.vector import checked_step_actions
from .base import EvoGymBase


class EvoTaskVectorEnv(VectorEnv):
    """`num_envs` envs of a batched task class (`task_kwargs` go to its constructor)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, task: type, num_envs: int = 1, max_episode_steps: int | None = None, **task_kwargs):
        if not (isinstance(task, type) and issubclass(task, EvoGymBase)):
            raise TypeError(f"task must be an EvoGymBase subclass, got {task!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or int(max_episode_steps) < 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        self.task = task(num_envs=int(num_envs), **task_kwargs)
        if self.task.num_envs != int(num_envs) or not self.task.sim.batched:
            raise ValueError(f"{task.__name__} must pass num_envs on to EvoGymBase.__init__ (got a "
                             f"{self.task.num_envs}-env simulation for num_envs={num_envs})")
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.single_action_space = self.task.action_space
        self.single_observation_space = self.task.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.render_mode = self.task.render_mode
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._started = False

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        obs, info = self.task.reset(seed=seed, options=options)
        self._elapsed[:] = 0
        self._started = True
        return np.asarray(obs, dtype=np.float64), dict(info)

    def step(self, actions):
        actions = checked_step_actions(actions, self.action_space.shape, self._started, "num_envs, actuators")
        obs, reward, terminated, truncated, info = self.task.step(actions)
        obs = np.asarray(obs, dtype=np.float64)
        reward = np.broadcast_to(np.asarray(reward, dtype=np.float64), (self.num_envs,)).copy()
        terminated = np.broadcast_to(np.asarray(terminated, dtype=bool), (self.num_envs,)).copy()
        truncated = np.broadcast_to(np.asarray(truncated, dtype=bool), (self.num_envs,)).copy()
        self._elapsed += 1
        if self.max_episode_steps is not None:
            truncated |= (self._elapsed >= self.max_episode_steps) & ~terminated
        infos = dict(info)
        ended = terminated | truncated
        if ended.any():
            infos["final_obs"], infos["_final_obs"] = obs.copy(), ended
            fresh, _ = self.task.reset(options={"envs": ended})
            obs = np.where(ended[:, None], np.asarray(fresh, dtype=np.float64), obs)
            self._elapsed[ended] = 0
        return obs, reward, terminated, truncated, infos

    def render(self):
        return self.task.render()

    def close_extras(self, **kwargs):
        self.task.close()
        self._started = False


__all__ = ["EvoTaskVectorEnv"]
