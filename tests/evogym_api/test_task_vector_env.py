"""A batched custom task (examples/evogym_tutorial/envs/simple_env_batched.py) steps N envs per
kernel call and gives each env the tutorial env's own values; `EvoTaskVectorEnv` makes a
gymnasium VectorEnv of it, through `gymnasium.make_vec` too."""
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from taichi_vox.evogym_api import EvoTaskVectorEnv

ROOT = Path(__file__).resolve().parents[2]
TUTORIAL = ROOT / "examples" / "evogym_tutorial"
BODY = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])


@pytest.fixture
def tutorial(monkeypatch):
    monkeypatch.chdir(TUTORIAL)
    monkeypatch.syspath_prepend(str(TUTORIAL))
    import envs  # noqa: F401  (registers SimpleWalkingEnv-v0 and SimpleWalkingBatched-v0)
    from envs.simple_env import SimpleWalkerEnvClass
    from envs.simple_env_batched import SimpleWalkerBatched

    return SimpleWalkerEnvClass, SimpleWalkerBatched


def test_batched_task_gives_every_env_the_tutorial_envs_values(tutorial):
    Single, Batched = tutorial
    rng = np.random.default_rng(1)
    vec = EvoTaskVectorEnv(Batched, 3, body=BODY)
    singles = [Single(BODY) for _ in range(3)]
    obs, _ = vec.reset(seed=0)
    for k, env in enumerate(singles):
        np.testing.assert_array_equal(obs[k], env.reset()[0])
    for _ in range(20):
        actions = rng.uniform(0.6, 1.6, size=vec.action_space.shape)
        obs, reward, terminated, truncated, _ = vec.step(actions)
        for k, env in enumerate(singles):
            o, r, done, _, _ = env.step(actions[k])
            np.testing.assert_array_equal(obs[k], o)
            assert reward[k] == r and terminated[k] == done
    one = Batched(BODY)  # the batched class with one env: the tutorial's shapes
    assert one.reset()[0].shape == singles[0].observation_space.shape


def test_same_step_autoreset_and_time_limit(tutorial):
    _, Batched = tutorial
    vec = EvoTaskVectorEnv(Batched, 2, max_episode_steps=4, body=BODY)
    first, _ = vec.reset()
    for t in range(4):
        obs, _, terminated, truncated, infos = vec.step(np.ones(vec.action_space.shape))
    assert truncated.all() and not terminated.any() and infos["_final_obs"].all()
    np.testing.assert_array_equal(obs, first)  # reset within the step that ended the episode
    assert not np.array_equal(infos["final_obs"], first)
    assert (vec.task.get_time() == 0).all()
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 22\)"):
        vec.step(np.ones((2, 3)))


def test_make_vec_from_the_registered_vector_entry_point(tutorial):
    vec = gym.make_vec("SimpleWalkingBatched-v0", num_envs=4, vectorization_mode="vector_entry_point", body=BODY)
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (4, 74) and vec.num_envs == 4
    obs, reward, *_ = vec.step(np.full(vec.action_space.shape, 1.2))
    assert reward.shape == (4,) and np.isfinite(obs).all()


def test_a_task_that_does_not_pass_num_envs_on_is_refused(tutorial):
    Single, _ = tutorial
    with pytest.raises(TypeError, match="num_envs"):
        EvoTaskVectorEnv(Single, 2, body=BODY)


def test_importing_envs_does_not_load_the_kernel_layer():
    code = ("import sys, taichi_vox.envs as e; from taichi_vox import EvoWorld; "
            "print('taichi_vox.evogym_api' in sys.modules, 'taichi' in sys.modules); "
            "from taichi_vox.envs import EvoGymBase; print(EvoGymBase.__module__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True,
                         cwd=ROOT)
    assert out.stdout.split() == ["False", "False", "taichi_vox.evogym_api.base"], out.stdout + out.stderr
