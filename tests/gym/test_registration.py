"""Every EvoGym task through gymnasium: ids, spaces, the 5-tuple, TimeLimit truncation,
make_vec with the vector entry point, and reproducible randomness (Catcher-v0,
BidirectionalWalker-v0 draw from the environment's own generator)."""
import gymnasium as gym
import numpy as np
import pytest

import taichi_vox  # noqa: F401  (registers the ids)
from taichi_vox.envs.task_worlds import TASK_IDS, task_info
from taichi_vox.gym.vector import VoxelVectorEnv

BIPED = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])


def test_every_task_is_registered_with_evogyms_episode_limit():
    for task_id in TASK_IDS:
        spec = gym.spec(f"taichi_vox/{task_id}")
        assert spec.max_episode_steps == task_info(task_id).max_episode_steps


@pytest.mark.parametrize("task_id", ["Walker-v0", "Carrier-v0", "UpStepper-v0", "AreaMaximizer-v0"])
def test_single_env_spaces_and_step(task_id):
    env = gym.make(f"taichi_vox/{task_id}", body=BIPED, arch="cpu")
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (22,) and (env.action_space.low == 0.6).all()
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float64
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
    assert np.isfinite(obs).all()


def test_time_limit_truncates_at_the_episode_limit():
    env = gym.make("taichi_vox/Walker-v0", body=BIPED, arch="cpu", max_episode_steps=12)
    env.reset(seed=0)
    flags = [env.step(np.ones(22))[3] for _ in range(12)]
    assert flags == [False] * 11 + [True]


def test_make_vec_is_one_batch_and_matches_single_envs():
    vec = gym.make_vec("taichi_vox/Carrier-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       body=BIPED, arch="cpu")
    assert isinstance(vec.unwrapped, VoxelVectorEnv) and vec.unwrapped.sim.batch.size == 3  # one batch
    single = gym.make("taichi_vox/Carrier-v0", body=BIPED, arch="cpu")
    obs_v, _ = vec.reset(seed=0)
    obs_s, _ = single.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(10):
        a = rng.uniform(0.6, 1.6, size=22)
        obs_v, rew_v, *_ = vec.step(np.tile(a, (3, 1)))
        obs_s, rew_s, *_ = single.step(a)
    np.testing.assert_array_equal(obs_v[1], obs_s)
    assert rew_v[2] == rew_s


@pytest.mark.parametrize("task_id", ["Catcher-v0", "BidirectionalWalker-v0"])
def test_random_tasks_are_reproducible_from_the_reset_seed(task_id):
    def episode(seed):
        env = gym.make_vec(f"taichi_vox/{task_id}", num_envs=2, vectorization_mode="vector_entry_point",
                           body=BIPED, arch="cpu")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(5):
            out.append(env.step(np.ones((2, 22)))[0])
        return np.array(out)

    a, b, c = episode(3), episode(3), episode(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_catcher_places_its_package_per_environment():
    env = VoxelVectorEnv("Catcher-v0", 4, body=BIPED, arch="cpu")
    env.reset(seed=1)
    offsets = env._state["offsets"]
    pos = env.sim.point_state()[:, 0]
    points = env.sim.world.object_points("package")
    package_x = pos[:, env.sim.batch.pos0.shape[1] + points.start:env.sim.batch.pos0.shape[1] + points.stop, 0].min(axis=1)
    np.testing.assert_allclose(package_x, (21 + offsets[:, 0]) * 0.1, atol=1e-12)
