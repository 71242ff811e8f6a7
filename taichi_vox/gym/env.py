"""A single gymnasium `Env` over one EvoGym task: the batched environment with one instance.

EvoGym's constructor arguments (body, connections, render_mode) plus taichi_vox's (arch,
precision, physics). TimeLimit truncation comes from gymnasium's registration, as for EvoGym.

Where this differs from EvoGym, on purpose:

- An episode that ended (terminated, or truncated at the task's episode limit, where the
  registered TimeLimit truncates it too) must be `reset()` before the next `step()`: that step
  raises a one-line RuntimeError naming `reset()`. (EvoGym's simulation goes on past the end;
  gymnasium's next-step autoreset belongs to `make_vec`.) ``gymnasium.make(id,
  max_episode_steps=K)`` changes only gymnasium's TimeLimit, which the env cannot see: with K
  below the task's limit a step past K goes on simulating (TimeLimit keeps answering
  truncated), with K above it the episode still ends at the task's limit.
- `render_mode="human"` is refused in one line (frames are drawn headless: "rgb_array",
  "img"); `make_env` is the registered entry point, a plain function, so that gymnasium passes
  the mode through instead of wrapping the env in its pygame HumanRendering.
- An action of the wrong shape is refused naming this env's action shape, e.g. (9,).
- `info` is empty: the padding masks of `make_vec` mean nothing for one body.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from .rendering import RENDER_MODES, check_render_mode
from .vector import VoxelVectorEnv

EPISODE_ENDED = "the episode has ended (terminated or truncated): call reset() before step()"


class VoxelEnv(gym.Env):
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}

    def __init__(self, task_id: str, body=None, connections=None, render_mode: str | None = None,
                 arch: str = "auto", precision: str = "f64", physics=None, catcher_offsets=None,
                 max_episode_steps: int | None = None):
        if body is None:
            raise ValueError(f"{task_id} needs a robot: gymnasium.make(..., body=<(h, w) material matrix>)")
        check_render_mode(render_mode)
        kwargs = {} if physics is None else {"physics": physics}
        self._vec = VoxelVectorEnv(task_id, 1, body=body, connections=connections, render_mode=render_mode,
                                   arch=arch, precision=precision, max_episode_steps=max_episode_steps,
                                   catcher_offsets=catcher_offsets, **kwargs)
        self.render_mode = render_mode
        self.action_space = self._vec.single_action_space
        self.observation_space = self._vec.single_observation_space
        self._ended = False

    @property
    def max_episode_steps(self) -> int:
        """Env steps after which the simulation truncates an episode (the task's EvoGym limit
        unless given), the limit gymnasium's TimeLimit has by registration."""
        return self._vec.max_episode_steps

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, _ = self._vec.reset(seed=seed, options=options)
        self._ended = False
        return obs[0], {}

    def step(self, action):
        if self._ended:
            raise RuntimeError(EPISODE_ENDED)
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape} (this env's action space), "
                             f"got {action.shape}")
        obs, reward, terminated, truncated, _ = self._vec.step(action[None])
        self._ended = bool(terminated[0] or truncated[0])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), {}

    def render(self):
        return self._vec.render()


def make_env(task_id: str, render_mode: str | None = None, **kwargs) -> VoxelEnv:
    """gymnasium's entry point for the taichi_vox ids (see the module docstring for why a function)."""
    return VoxelEnv(task_id, render_mode=render_mode, **kwargs)

