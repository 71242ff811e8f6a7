"""The kernel's observations, rewards and terminations against the NumPy reference, on every task.

Every one of EvoGym's 32 tasks runs 50 steps of seeded random actions in one batch of three
different bodies, with an episode limit of 13 so that environments reset on their own (and
earlier where the task terminates them), through `VoxelVectorEnv` (one kernel call per step)
and through `reference.host_env.HostVectorEnv` (the same physics, the task computed on the host
from the points by the NumPy definitions). They agree step for step: flags and masks exactly,
observations and rewards to 1e-12 (the kernel sums in the same order; the margin covers Taichi's
own libm), but for the orientation's reflection tie at rest (see `assert_observations_equal`).
On the floor / ceiling sensing tasks an environment whose robot COM sits on a voxel edge to
1e-9 (a symmetric body at rest) is left out of that step's observation check: EvoGym's columns
flip there for a last-bit change of the COM (bench/parity_tasks.py's "sensing ties"), and the
kernel's sum may round differently from NumPy's. Catcher-v0's reference runs each environment in
a world built at its drawn offsets; the kernel runs them as one batch with per-instance placements.
"""
import numpy as np
import pytest

from reference.host_env import HostVectorEnv
from taichi_vox.envs.constants import EVOGYM_PI
from taichi_vox.envs.task_worlds import TASK_IDS
from taichi_vox.gym.vector import VoxelVectorEnv

STEPS = 50
LIMIT = 13
TOL = 1e-12
BODIES = [
    np.array([[3, 3, 3], [3, 0, 3]]),  # biped
    np.array([[0, 4, 2], [1, 3, 4], [3, 0, 3]]),  # mixed materials
    np.array([[4, 4], [3, 3]]),
]


def assert_observations_equal(obs, ref, where: str):
    """Equal to TOL, but for the orientation's reflection tie: a body at rest has an angle of
    ~1e-9 whose summed cross product is rounding noise, so EvoGym's estimate may read it as angle
    or as 2 x 3.1415926 - angle (an entry within 1e-6 of 0 or of that on both sides is a tie)."""
    obs, ref = np.asarray(obs), np.asarray(ref)
    near_zero = lambda v: np.minimum(np.abs(v), np.abs(2 * EVOGYM_PI - v)) < 1e-6  # noqa: E731
    bad = (np.abs(obs - ref) > TOL) & ~(near_zero(obs) & near_zero(ref))
    assert not bad.any(), f"{where}: {np.argwhere(bad)[:5].tolist()} kernel {obs[bad][:5]} reference {ref[bad][:5]}"


def _both(task_id: str, seed: int = 0):
    kernel = VoxelVectorEnv(task_id, len(BODIES), bodies=BODIES, arch="cpu", max_episode_steps=LIMIT)
    host = HostVectorEnv(task_id, BODIES, max_episode_steps=LIMIT)
    return kernel, host


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_kernel_task_equals_the_numpy_reference(task_id):
    kernel, host = _both(task_id)
    obs, info = kernel.reset(seed=3)
    ref_obs, ref_valid = host.reset(seed=3)
    np.testing.assert_array_equal(info["observation_mask"], ref_valid)
    sensing = any(p.kind in ("floor", "ceil") for p in kernel.task.observation)
    exact = ~host.sensor_ties() if sensing else np.ones(len(BODIES), dtype=bool)
    assert_observations_equal(obs[exact], ref_obs[exact], f"{task_id} reset")
    rng = np.random.default_rng(1)
    resets, tie_steps = 0, 0
    for t in range(STEPS):
        actions = rng.uniform(0.5, 1.7, size=kernel.action_space.shape)
        obs, reward, term, trunc, info = kernel.step(actions)
        ref_obs, ref_valid, ref_reward, ref_term, ref_trunc = host.step(actions)
        where = f"{task_id} step {t + 1}"
        np.testing.assert_array_equal(term, ref_term, err_msg=where)
        np.testing.assert_array_equal(trunc, ref_trunc, err_msg=where)
        np.testing.assert_array_equal(info["observation_mask"], ref_valid, err_msg=where)
        np.testing.assert_allclose(reward, ref_reward, rtol=0, atol=TOL, err_msg=where)
        exact = ~host.sensor_ties() if sensing else np.ones(len(BODIES), dtype=bool)
        assert_observations_equal(obs[exact], ref_obs[exact], where)
        tie_steps += int((~exact).sum())
        resets += int((term | trunc).sum())
    assert resets >= len(BODIES)  # every environment was reset at least once on its own
    assert tie_steps <= STEPS  # a tie is a rest state's exact symmetry, not the rule


def test_catcher_starts_are_per_environment_and_reproducible():
    def starts(seed):
        env = VoxelVectorEnv("Catcher-v0", 6, body=BODIES[0], arch="cpu")
        obs, _ = env.reset(seed=seed)
        return obs[:, :2], env._state["offsets"].copy()  # package COM - robot COM, and the draws

    (a, off_a), (b, off_b), (c, _) = starts(5), starts(5), starts(6)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(off_a, off_b)
    assert len({tuple(o) for o in off_a}) > 1  # the environments start from different placements
    assert not np.array_equal(a, c)
    # the package sits where the drawn offset puts it (EvoGym's cell 21 + dx, 41 + dy)
    robot_x = a[:, 0] * 0  # the robot starts at the same place in every environment
    assert np.ptp(a[:, 0] - 0.1 * off_a[:, 0] - robot_x) < 1e-9
