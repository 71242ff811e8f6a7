"""EvoGym's tutorial walker task (envs/simple_env.py), written once for 1 or N envs.

The same reward (COM x gained this step, -3 on an unstable step, +1 and done past x = 28
voxels) and observation (COM velocity, then the points relative to the COM) as the tutorial,
with ``axis=-1`` reductions and ``[..., 0]`` indexing, so that one class serves
``SimpleWalkerBatched(body)`` (one env, the tutorial's shapes) and
``SimpleWalkerBatched(body, num_envs=256)`` (every array with a leading env axis, all envs
stepped by one kernel call). `EvoTaskVectorEnv` makes a gymnasium VectorEnv of it.
"""
from __future__ import annotations

import os
from typing import Any, Dict, Optional

import numpy as np
from gymnasium import spaces

from taichi_vox import EvoWorld
from taichi_vox.envs import EvoGymBase

WORLD_FILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "world_data",
                          "simple_walker_env.json")


class SimpleWalkerBatched(EvoGymBase):

    def __init__(self, body: np.ndarray, connections: Optional[np.ndarray] = None,
                 render_mode: Optional[str] = None, render_options: Optional[Dict[str, Any]] = None,
                 num_envs: Optional[int] = None, **sim_options):
        self.world = EvoWorld.from_json(WORLD_FILE)
        self.world.add_from_array("robot", body, 1, 1, connections=connections)
        EvoGymBase.__init__(self, world=self.world, render_mode=render_mode, render_options=render_options,
                            num_envs=num_envs, **sim_options)  # (arch, precision, ... : see EvoSim)
        num_actuators = self.get_actuator_indices("robot").size
        obs_size = self.reset()[0].shape[-1]
        self.action_space = spaces.Box(low=0.6, high=1.6, shape=(num_actuators,), dtype=float)
        self.observation_space = spaces.Box(low=-100.0, high=100.0, shape=(obs_size,), dtype=float)
        self.default_viewer.track_objects("robot")

    def _observation(self) -> np.ndarray:
        return np.concatenate((self.get_vel_com_obs("robot"), self.get_relative_pos_obs("robot")), axis=-1)

    def step(self, action):
        com_1 = np.mean(self.object_pos_at_time(self.get_time(), "robot"), axis=-1)
        unstable = super().step({"robot": action})
        com_2 = np.mean(self.object_pos_at_time(self.get_time(), "robot"), axis=-1)
        reward = com_2[..., 0] - com_1[..., 0]
        reward = reward - 3.0 * unstable
        goal = com_2[..., 0] > 28
        reward = reward + 1.0 * goal
        done = unstable | goal
        return self._observation(), reward, done, np.zeros_like(done), {}

    def reset(self, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        super().reset(seed=seed, options=options)
        return self._observation(), {}
