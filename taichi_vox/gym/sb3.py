"""stable-baselines3's `VecEnv` over a batched taichi_vox environment, so that SB3's algorithms
(PPO, A2C, SAC, ...) step every environment of one batch in one kernel call.

    from stable_baselines3 import PPO
    from taichi_vox.gym.sb3 import SB3VecEnv

    venv = SB3VecEnv(gym.make_vec("taichi_vox/Walker-v0", num_envs=64, body=body,
                                  vectorization_mode="vector_entry_point", autoreset_mode="same_step"))
    PPO("MlpPolicy", venv).learn(100_000)

SB3 resets an environment within the step that ends it and expects the last observation in
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` on a time-limit
end; that is gymnasium's same-step autoreset, so the wrapped env must use it (the default,
next-step autoreset, is refused in one line). stable-baselines3 is not a dependency of
taichi_vox: importing this module needs it installed (``pip install stable-baselines3``).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env import VecEnv


class SB3VecEnv(VecEnv):
    """A gymnasium `VectorEnv` with same-step autoreset, as SB3's `VecEnv`."""

    def __init__(self, env: VectorEnv):
        mode = env.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs same-step autoreset, got {getattr(mode, 'value', mode)!r}: "
                             "make the env with autoreset_mode='same_step'")
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self.render_mode = getattr(env, "render_mode", None)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]  # SB3's seed(s) gives seed + i to env i: the batch takes the first
        obs, _ = self.env.reset(seed=seed, options=self._options[0] or None)
        self._reset_seeds()
        self._reset_options()
        return np.asarray(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        obs, terminated, truncated = np.asarray(obs), np.asarray(terminated), np.asarray(truncated)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        ended = info.get("_final_obs", np.zeros(self.num_envs, dtype=bool))
        for i in np.flatnonzero(ended):
            infos[i]["terminal_observation"] = np.asarray(info["final_obs"][i])
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, np.asarray(reward, dtype=np.float32), terminated | truncated, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * len(list(self._get_indices(indices)))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))

    def get_images(self):
        return [self.env.render()] + [None] * (self.num_envs - 1)
