"""A single gymnasium `Env` over one EvoGym task: the batched environment with one instance.

EvoGym's constructor arguments (body, connections, render_mode) plus taichi_vox's (arch,
precision, physics). TimeLimit truncation comes from gymnasium's registration, as for EvoGym.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from .rendering import RENDER_MODES
from .vector import VoxelVectorEnv


class VoxelEnv(gym.Env):
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}

    def __init__(self, task_id: str, body=None, connections=None, render_mode: str | None = None,
                 arch: str = "auto", precision: str = "f64", physics=None, catcher_offsets=None,
                 max_episode_steps: int | None = None):
        if body is None:
            raise ValueError(f"{task_id} needs a robot: gymnasium.make(..., body=<(h, w) material matrix>)")
        kwargs = {} if physics is None else {"physics": physics}
        self._vec = VoxelVectorEnv(task_id, 1, body=body, connections=connections, render_mode=render_mode,
                                   arch=arch, precision=precision, max_episode_steps=max_episode_steps,
                                   catcher_offsets=catcher_offsets, **kwargs)
        self.render_mode = render_mode
        self.action_space = self._vec.single_action_space
        self.observation_space = self._vec.single_observation_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self._vec.reset(seed=seed, options=options)
        return obs[0], {k: v[0] for k, v in info.items()}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(1, -1)
        obs, reward, terminated, truncated, info = self._vec.step(action)
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), {k: v[0] for k, v in info.items()}

    def render(self):
        return self._vec.render()
