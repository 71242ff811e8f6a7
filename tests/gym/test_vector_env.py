"""The gymnasium layer on a hand-declared task: one kernel call per step for every environment,
gymnasium 1.x next-step autoreset, truncation, padding masks for different bodies, rendering."""
import numpy as np
import pytest

from taichi_vox.envs.tasks import ObsPart, RewardRule, Task
from taichi_vox.gym.vector import VoxelVectorEnv

BIPED = np.array([[3, 3, 3], [3, 0, 3]])
SMALL = np.array([[4, 4]])

# the robot's points minus its COM; reward the COM's x displacement, -3 and the end when unstable,
# and the end past x = 0.6 (no bonus)
DX_TASK = Task("Walker-v0", observation=(ObsPart("rel"),),
               rule=RewardRule("dx", values={"goal_x": 0.6, "goal_bonus": 0.0}))


def com_x(env):
    """(N,) each environment's robot COM x now."""
    pos = env.sim.point_state()[:, 0]
    n = env.sim.robot_points()
    return np.array([pos[i, :k, 0].mean() for i, k in enumerate(n)])


def test_step_reward_is_the_com_displacement_and_masks_pad_smaller_bodies():
    env = VoxelVectorEnv(DX_TASK, 2, bodies=[BIPED, SMALL], arch="cpu", max_episode_steps=50)
    obs, info = env.reset(seed=0)
    assert obs.shape == (2, 2 * 12) and env.action_space.shape == (2, 5)
    assert info["observation_mask"][1].sum() == 2 * 6 and info["action_mask"][1].tolist() == [1, 1, 0, 0, 0]
    x0 = com_x(env)
    obs, reward, term, trunc, info = env.step(np.full((2, 5), 1.6))
    np.testing.assert_allclose(reward, com_x(env) - x0, atol=1e-15)
    assert not term.any() and not trunc.any() and (obs[1, 12:] == 0).all()


def test_truncation_then_next_step_autoreset():
    env = VoxelVectorEnv(DX_TASK, 2, body=BIPED, arch="cpu", max_episode_steps=3)
    first, _ = env.reset(seed=0)
    for k in range(3):
        obs, reward, term, trunc, _ = env.step(np.full((2, 5), 1.2))
    assert trunc.all() and not term.any()
    obs, reward, term, trunc, _ = env.step(np.full((2, 5), 1.2))  # resets, ignoring the action
    np.testing.assert_array_equal(obs, first)
    assert (reward == 0).all() and not term.any() and not trunc.any()
    obs, reward, term, trunc, _ = env.step(np.full((2, 5), 1.2))
    assert not np.array_equal(obs, first)


def test_batched_environments_match_single_ones_and_clip_actions():
    rng = np.random.default_rng(1)
    acts = rng.uniform(0.0, 2.0, size=(20, 3, 5))  # out of range: clipped to [0.6, 1.6]
    batch = VoxelVectorEnv(DX_TASK, 3, bodies=[BIPED, SMALL, BIPED], arch="cpu")
    batch.reset()
    rewards = np.array([batch.step(a)[1] for a in acts])
    final = batch.sim.point_state()[:, 0]
    for i, body in enumerate([BIPED, SMALL, BIPED]):
        single = VoxelVectorEnv(DX_TASK, 1, body=body, arch="cpu")
        single.reset()
        n_act = single.action_space.shape[1]
        mine = np.array([single.step(np.clip(a[i:i + 1, :n_act], 0.6, 1.6))[1][0] for a in acts])
        n = single.sim.robot_points()[0]
        np.testing.assert_array_equal(single.sim.point_state()[0, 0, :n], final[i, :n])  # the same physics, bit for bit
        np.testing.assert_allclose(mine, rewards[:, i], rtol=0, atol=1e-15)


def test_bad_input_is_refused_with_a_clear_message():
    with pytest.raises(ValueError, match="either body"):
        VoxelVectorEnv(DX_TASK, 2, arch="cpu")
    with pytest.raises(ValueError, match="unknown task"):
        VoxelVectorEnv("Walker-v9", 2, body=BIPED, arch="cpu")
    with pytest.raises(ValueError, match="render_mode"):
        VoxelVectorEnv(DX_TASK, 1, body=BIPED, render_mode="human", arch="cpu")
    env = VoxelVectorEnv(DX_TASK, 2, body=BIPED, arch="cpu")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.ones((2, 5)))
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.ones((2, 4)))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full((2, 5), np.nan))


def test_rgb_frames_are_drawn_headless():
    env = VoxelVectorEnv(DX_TASK, 1, body=BIPED, render_mode="rgb_array", arch="cpu")
    env.reset()
    frame = env.render()
    assert frame.shape == (320, 640, 3) and frame.dtype == np.uint8
    assert (frame < 100).any() and (frame == 255).any()  # dark ground and robot cells on white


def test_same_step_autoreset_equals_next_step_with_the_reset_step_left_out():
    acts = np.random.default_rng(2).uniform(0.6, 1.6, size=(6, 2, 5))
    nxt = VoxelVectorEnv(DX_TASK, 2, body=BIPED, arch="cpu", max_episode_steps=3)
    same = VoxelVectorEnv(DX_TASK, 2, body=BIPED, arch="cpu", max_episode_steps=3, autoreset_mode="same_step")
    first, _ = nxt.reset(seed=0)
    np.testing.assert_array_equal(same.reset(seed=0)[0], first)
    next_steps = [nxt.step(a) for a in acts[:3]]
    reset_step = nxt.step(acts[3])  # next-step autoreset: this step only resets (reward 0)
    np.testing.assert_array_equal(reset_step[0], first)
    next_steps += [nxt.step(a) for a in acts[3:]]
    for t, a in enumerate(acts):
        obs, reward, term, trunc, info = same.step(a)
        n_obs, n_reward, n_term, n_trunc, _ = next_steps[t]
        np.testing.assert_array_equal(reward, n_reward)
        assert (term == n_term).all() and (trunc == n_trunc).all()
        if t in (2, 5):  # an episode's last step: its first observation of the next, the last in info
            assert trunc.all() and info["_final_obs"].all()
            np.testing.assert_array_equal(info["final_obs"], n_obs)
            np.testing.assert_array_equal(obs, first)
        else:
            np.testing.assert_array_equal(obs, n_obs)
            assert "_final_obs" not in info
    with pytest.raises(ValueError, match="autoreset_mode"):
        VoxelVectorEnv(DX_TASK, 1, body=BIPED, arch="cpu", autoreset_mode="disabled")
