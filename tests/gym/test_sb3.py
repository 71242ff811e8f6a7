"""stable-baselines3's VecEnv over a batched env: SB3's same-step reset contract
(terminal_observation, TimeLimit.truncated), seeding, and PPO learning on it."""
import numpy as np
import pytest
from stable_baselines3 import PPO

from taichi_vox.gym.sb3 import SB3VecEnv
from taichi_vox.gym.vector import VoxelVectorEnv

from test_vector_env import BIPED, DX_TASK


def batch(**kw):
    return VoxelVectorEnv(DX_TASK, 2, body=BIPED, arch="cpu", max_episode_steps=3, autoreset_mode="same_step", **kw)


def test_episode_ends_follow_sb3s_contract():
    venv = SB3VecEnv(batch())
    venv.seed(5)
    first = venv.reset()
    reference = batch()
    np.testing.assert_array_equal(first, reference.reset(seed=5)[0])
    for t in range(3):
        obs, reward, done, infos = venv.step(np.full((2, 5), 1.2))
        ref_obs, ref_reward, _, _, ref_info = reference.step(np.full((2, 5), 1.2))
        np.testing.assert_array_equal(reward, ref_reward.astype(np.float32))
    assert done.all() and reward.dtype == np.float32
    np.testing.assert_array_equal(obs, first)  # already reset, as SB3 expects
    for i in range(2):
        np.testing.assert_array_equal(infos[i]["terminal_observation"], ref_info["final_obs"][i])
        assert infos[i]["TimeLimit.truncated"] is True


def test_next_step_autoreset_is_refused_in_one_line():
    with pytest.raises(ValueError, match="autoreset_mode='same_step'"):
        SB3VecEnv(VoxelVectorEnv(DX_TASK, 2, body=BIPED, arch="cpu"))


def test_ppo_learns_on_the_batch():
    venv = SB3VecEnv(batch())
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0)
    model.learn(total_timesteps=32)
    assert model.num_timesteps == 32
