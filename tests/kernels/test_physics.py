"""Physics invariants of the batched kernel, and agreement with EvoGym's published trace."""
import numpy as np
import pytest

import taichi_vox as tv
from taichi_vox.evaluation import simulate
from taichi_vox.envs import get_world

EXAMPLE = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
MIXED = np.array([[1, 3, 2], [4, 0, 3], [3, 1, 4]])
SMALL = np.array([[3, 3], [3, 3]])
TALL = np.array([[4], [4], [1]])
GRAVITY, DRAG = 110.0, 0.1

# spec section 10, mapping A (fixed controller), COM after n env steps
SPEC_TRACE = {
    "walker": {1: (0.350163558577, 0.352010927308), 2: (0.350301181204, 0.356093664675),
               5: (0.350711489710, 0.368430367622), 10: (0.351388249119, 0.369045343506)},
    "bridge": {1: (0.449811371271, 0.751954001949), 2: (0.449500274550, 0.754674831847),
               5: (0.448709010941, 0.762981888262), 10: (0.447169594673, 0.760834171369)},
}


def constant_actions(n_bodies, steps, value, n_act=25):
    return np.full((n_bodies, steps, n_act), value)


@pytest.mark.parametrize("env", ["walker", "bridge"])
def test_fixed_controller_matches_published_evogym_trace(env):
    res = tv.evaluate([EXAMPLE], env=env, steps=10, arch="cpu", record_com=True)
    for n, com in SPEC_TRACE[env].items():
        np.testing.assert_allclose(res.com[0, n], com, atol=2e-12)


def test_rest_stability_at_ratio_one():
    res = tv.evaluate([EXAMPLE, MIXED], env="walker", steps=100, arch="cpu", record_com=True,
                      controller=constant_actions(2, 100, 1.0))
    drift = np.abs(res.com[:, -1] - res.com[:, 0])
    assert drift.max() < 0.02  # EvoGym's own settling bounce is about 0.01
    assert not res.unstable.any()


def free_fall_height(t):
    """COM height change under gravity with linear drag 0.1 (unit masses), from rest."""
    k = DRAG
    return -(GRAVITY / k) * (t - (1 - np.exp(-k * t)) / k)


def test_free_fall_and_momentum_without_contact():
    """Airborne and actuated: COM x stays put and COM y follows gravity with drag."""
    steps = 15
    rng = np.random.default_rng(0)
    acts = rng.uniform(0.8, 1.2, size=(2, steps, 22))
    res, _ = simulate([MIXED, EXAMPLE], "walker", acts, steps, "cpu", robot_origin=(20, 4))
    t = np.arange(steps + 1) * 30 * 1e-4
    for i in range(2):
        com = res.com[i]
        assert np.abs(com[:, 0] - com[0, 0]).max() < 1e-9
        np.testing.assert_allclose(com[:, 1] - com[0, 1], free_fall_height(t), atol=1e-9)


def test_fixed_points_never_move():
    world = get_world("bridge")
    res, sim = simulate([EXAMPLE], "bridge", "fixed", 40, "cpu")
    pos = sim.positions()[0]
    PR = sim.batch.pos0.shape[1]
    terrain_now = pos[PR:PR + world.terrain.n_points]
    fixed = world.terrain.fixed
    np.testing.assert_array_equal(terrain_now[fixed], world.terrain.positions[fixed])
    assert np.abs(terrain_now[~fixed] - world.terrain.positions[~fixed]).max() > 1e-4  # the deck moves


@pytest.mark.parametrize("env", ["walker", "bridge"])
def test_mixed_batch_is_bit_identical_to_single_runs(env):
    bodies = [EXAMPLE, MIXED, SMALL, TALL]
    steps = 12
    batch = tv.evaluate(bodies, env=env, steps=steps, arch="cpu", record_com=True)
    again = tv.evaluate(bodies, env=env, steps=steps, arch="cpu", record_com=True)
    np.testing.assert_array_equal(batch.com, again.com)
    for i, body in enumerate(bodies):
        alone = tv.evaluate([body], env=env, steps=steps, arch="cpu", record_com=True)
        np.testing.assert_array_equal(alone.com[0], batch.com[i])
        assert alone.fitness[0] == batch.fitness[i]


def test_unstable_robot_is_flagged_and_leaves_batch_mates_alone():
    """Collapse one robot's points onto its centre: its cells all overlap, which is unstable."""
    from taichi_vox.evaluation import BatchSimulation, _controller_plan, episode_result
    from taichi_vox.envs.voxel_object import build_voxel_object
    from taichi_vox.kernels.batch import pack_robots
    from taichi_vox.kernels.runtime import ensure_runtime

    world = get_world("walker")
    robots = [build_voxel_object(b, world.robot_origin) for b in (EXAMPLE, MIXED)]
    batch = pack_robots(robots)
    n0 = robots[0].n_points
    centre = batch.pos0[0, :n0].mean(axis=0)
    batch.pos0[0, :n0] = centre + 0.05 * (batch.pos0[0, :n0] - centre) + np.array([0.0, 0.3])
    ensure_runtime("cpu")
    sim = BatchSimulation(batch, world, "f64")
    sim.run(10, _controller_plan("fixed", None, batch, 10, False))
    res = episode_result(sim)
    assert res.unstable.tolist() == [True, False]
    assert res.steps[0] == 1 and res.steps[1] == 10
    assert res.fitness[0] == pytest.approx(0.0 - 3.0 - 0.05 + 5.0)
    assert np.isnan(res.com[0, 2:]).all()
    alone = tv.evaluate([MIXED], env="walker", steps=10, arch="cpu", record_com=True)
    np.testing.assert_array_equal(alone.com[0], res.com[1])


def test_goal_reached_ends_episode_with_bonus():
    """A robot placed past Walker's goal line (x > 9.9) finishes after its first env step."""
    res, _ = simulate([EXAMPLE], "walker", "fixed", 50, "cpu", robot_origin=(97, 1))
    assert res.com[0, 0, 0] > 9.9
    assert res.reached_goal[0] and not res.unstable[0]
    assert res.steps[0] == 1
    assert res.fitness[0] == pytest.approx(res.dx[0] + 1.0 - 0.05 + 5.0)
    assert np.isnan(res.com[0, 2:]).all() and np.isfinite(res.com[0, :2]).all()


def test_fitness_formula_for_full_episode():
    res = tv.evaluate([SMALL], env="walker", steps=20, arch="cpu", record_com=True)
    assert res.steps[0] == 20 and not res.reached_goal[0] and not res.unstable[0]
    assert res.fitness[0] == pytest.approx(res.com[0, 20, 0] - res.com[0, 0, 0] - 0.05 * 4 + 5.0)


def test_float32_runs_and_stays_close_for_a_few_steps():
    r64 = tv.evaluate([EXAMPLE, MIXED], env="walker", steps=5, arch="cpu", record_com=True)
    r32 = tv.evaluate([EXAMPLE, MIXED], env="walker", steps=5, arch="cpu", record_com=True,
                      precision="f32")
    assert np.isfinite(r32.com).all()
    np.testing.assert_allclose(r32.com, r64.com, atol=5e-3)


@pytest.mark.parametrize(
    "bodies, match",
    [
        ([EXAMPLE, np.array([[3, 0], [0, 3]])], "body 1 is not 4-connected"),
        ([np.array([[1, 1], [2, 2]])], "body 0 has no actuator"),
        ([np.array([[3, 7]])], "body 0 has material codes \\[7\\]"),
        ([np.array([[3.5, 3]])], "body 0 must hold integer"),
        ([np.zeros((0, 3), dtype=int)], "body 0 is empty"),
        ([np.zeros((2, 2), dtype=int)], "body 0 is empty"),
        ([np.full((11, 3), 3)], "body 0 is 11x3, larger than 10x10"),
        ([EXAMPLE, np.array([3, 3])], "body 1 must be a 2-D matrix"),
        ([], "no bodies"),
    ],
)
def test_bad_bodies_raise_value_error(bodies, match):
    with pytest.raises(ValueError, match=match):
        tv.evaluate(bodies, env="walker", steps=5, arch="cpu")


def test_bad_options_raise_value_error():
    with pytest.raises(ValueError, match="unknown env 'moon'"):
        tv.evaluate([EXAMPLE], env="moon", steps=5)
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        tv.evaluate([EXAMPLE], steps=0)
    with pytest.raises(ValueError, match="unknown precision"):
        tv.evaluate([EXAMPLE], precision="f16")
    with pytest.raises(ValueError, match="unknown arch"):
        tv.evaluate([EXAMPLE], steps=2, arch="tpu")
    with pytest.raises(ValueError, match="action array must have shape \\(1, 5, 22\\)"):
        tv.evaluate([EXAMPLE], steps=5, controller=np.ones((1, 5, 3)), arch="cpu")
