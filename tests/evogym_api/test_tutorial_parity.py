"""EvoGym's two tutorials, run with only `evogym` replaced by `taichi_vox` (and the window render
replaced by a headless one), agree with EvoGym 2.0.0's values recorded by
bench/record_evogym_tutorial.py (tests/data/evogym_tutorial.npz): within 1e-6 over the first
100 steps, and the episode return within 2 %."""
import os
import random
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TUTORIAL = ROOT / "examples" / "evogym_tutorial"
sys.path.insert(0, str(ROOT / "bench"))
import record_evogym_tutorial as recorded  # noqa: E402  (the recorder's seeds, steps and body)

DATA = np.load(ROOT / "tests" / "data" / "evogym_tutorial.npz")
TOL = 1e-6
PARITY_STEPS = 100


def assert_orientation(ours: float, evogym: float) -> None:
    """EvoGym's orientation estimate within 1e-6 where it is well conditioned. An object that has
    hardly turned (a falling box) is not: its estimate clamps each point's cosine to 0.99999
    when rounding takes it past 1, so last-bit differences of the positions move it by up to
    0.0045 rad, or across 0 to 2 pi (kernels.readback says the same of the kernel's copy)."""
    gap = abs((ours - evogym + np.pi) % (2 * np.pi) - np.pi)
    near_zero = min(evogym, 2 * np.pi - evogym) < 0.01
    assert gap < (0.005 if near_zero else TOL), (ours, evogym)


@pytest.fixture
def in_tutorial_folder(monkeypatch):
    """The tutorials open world_data/... relative to the working folder, as EvoGym's do."""
    monkeypatch.chdir(TUTORIAL)
    monkeypatch.syspath_prepend(str(TUTORIAL))


def test_basic_api_matches_evogym(in_tutorial_folder):
    from taichi_vox import EvoSim, EvoViewer, EvoWorld, sample_robot

    random.seed(recorded.BASIC_SEED)
    np.random.seed(recorded.BASIC_SEED)
    world = EvoWorld.from_json(os.path.join('world_data', 'simple_environment.json'))
    world.pretty_print()
    robot_structure, robot_connections = sample_robot((5, 5))
    np.testing.assert_array_equal(robot_structure, DATA["basic_structure"])  # the same draws as EvoGym's
    world.add_from_array(name='robot', structure=robot_structure, x=3, y=1, connections=robot_connections)
    sim = EvoSim(world)
    sim.reset()
    viewer = EvoViewer(sim)
    viewer.track_objects('robot', 'box')
    np.testing.assert_array_equal(sim.get_actuator_indices("robot"), DATA["basic_actuators"])
    for i in range(PARITY_STEPS):
        sim.set_action('robot', np.random.uniform(low=0.6, high=1.6, size=(sim.get_dim_action_space('robot'),)))
        assert sim.step() == bool(DATA["basic_unstable"][i])
        frame = viewer.render('img')
        t = sim.get_time()
        assert t == DATA["basic_times"][i]
        for name in ("robot", "box"):
            np.testing.assert_allclose(sim.object_pos_at_time(t, name), DATA[f"basic_{name}_pos"][i + 1], atol=TOL,
                                       rtol=0, err_msg=f"{name} positions at step {i + 1}")
            np.testing.assert_allclose(sim.object_vel_at_time(t, name), DATA[f"basic_{name}_vel"][i + 1],
                                       atol=TOL * 100, rtol=TOL, err_msg=f"{name} velocities at step {i + 1}")
            assert_orientation(sim.object_orientation_at_time(t, name), DATA[f"basic_{name}_ort"][i + 1])
        np.testing.assert_allclose(sim.pos_at_time(t), DATA["basic_all_pos"][i + 1], atol=TOL, rtol=0)
    assert frame.shape == (600, 1200, 3) and frame.dtype == np.uint8
    for k, t in enumerate(DATA["basic_history_times"]):  # EvoGym's history: every completed step is kept
        np.testing.assert_allclose(sim.pos_at_time(int(t)), DATA["basic_history_pos"][k], atol=TOL, rtol=0)
        np.testing.assert_allclose(sim.vel_at_time(int(t)), DATA["basic_history_vel"][k], atol=TOL * 100, rtol=TOL)


def test_custom_env_matches_evogym(in_tutorial_folder):
    from envs.simple_env import SimpleWalkerEnvClass  # the tutorial's code, imports changed

    env = SimpleWalkerEnvClass(np.array(recorded.WALKER_BODY), render_mode="img")
    obs, _ = env.reset()
    actions, rewards = DATA["walker_actions"], DATA["walker_rewards"]
    total = 0.0
    for i, action in enumerate(actions):
        if i <= PARITY_STEPS:
            np.testing.assert_allclose(obs, DATA["walker_obs"][i], atol=TOL * 100, rtol=TOL, err_msg=f"obs at {i}")
            np.testing.assert_allclose(obs[2:], DATA["walker_obs"][i][2:], atol=TOL, rtol=0)  # positions
            np.testing.assert_allclose(env.get_pos_com_obs("robot"), DATA["walker_pos_com"][i], atol=TOL, rtol=0)
            assert_orientation(env.get_ort_obs("robot")[0], DATA["walker_ort"][i][0])
            np.testing.assert_allclose(env.get_floor_obs("robot", ["ground"], recorded.SIGHT),
                                       DATA["walker_floor"][i], atol=TOL, rtol=0)
            np.testing.assert_allclose(env.get_ceil_obs("robot", ["ground"], recorded.SIGHT),
                                       DATA["walker_ceil"][i], atol=TOL, rtol=0)
        obs, reward, done, truncated, _ = env.step(action)
        if i < PARITY_STEPS:
            assert abs(reward - rewards[i]) < TOL
        total += reward
        assert done == bool(DATA["walker_dones"][i])
    assert env.render().shape == (600, 1200, 3)
    expected = rewards.sum()
    assert abs(total - expected) <= 0.02 * abs(expected), (total, expected)


def test_the_ported_basic_api_file_itself_matches_evogym(in_tutorial_folder):
    """examples/evogym_tutorial/basic_api.py as shipped (its 500-step loop cut to 100), seeded as
    the recorder seeds EvoGym: every step's state, read back from EvoSim's full history."""
    source = (TUTORIAL / "basic_api.py").read_text()
    assert "from taichi_vox import EvoWorld, EvoSim, EvoViewer, sample_robot" in source and "evogym" not in \
        source.split("\n", 2)[2]  # (past the two header comment lines)
    random.seed(recorded.BASIC_SEED)
    np.random.seed(recorded.BASIC_SEED)
    namespace = {"__name__": "basic_api"}
    exec(compile(source.replace("range(500)", f"range({PARITY_STEPS})"), "basic_api.py", "exec"), namespace)
    sim = namespace["sim"]
    assert sim.get_time() == PARITY_STEPS
    for t in range(PARITY_STEPS + 1):
        np.testing.assert_allclose(sim.pos_at_time(t), DATA["basic_all_pos"][t], atol=TOL, rtol=0, err_msg=f"t={t}")
