"""`taichi_vox.EvoSim` / `EvoViewer` / `envs.EvoGymBase`: one-line refusals naming the item, the
unstable step as EvoGym reports it, history semantics, and the batched form (`num_envs=N`)
equal, bit for bit, to N single simulations."""
from pathlib import Path

import numpy as np
import pytest

from taichi_vox import EvoSim, EvoViewer, EvoWorld
from taichi_vox.envs import EvoGymBase

ROOT = Path(__file__).resolve().parents[2]
WALKER_JSON = str(ROOT / "examples" / "evogym_tutorial" / "world_data" / "simple_walker_env.json")
BOX_JSON = str(ROOT / "examples" / "evogym_tutorial" / "world_data" / "simple_environment.json")
DATA = np.load(ROOT / "tests" / "data" / "evogym_tutorial.npz")
BODY = np.array([[3, 1, 4], [0, 2, 3], [3, 3, 0]])


def walker_world(body=BODY) -> EvoWorld:
    world = EvoWorld.from_json(WALKER_JSON)
    world.add_from_array("robot", body, 1, 1)
    return world


def one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


def test_bad_names_actions_and_times_are_one_line_naming_the_item():
    sim = EvoSim(walker_world(), arch="cpu")
    with pytest.raises(ValueError) as err:
        sim.object_pos_at_time(0, "package")
    assert one_line(err) == "package is not a valid object name"
    with pytest.raises(ValueError) as err:
        sim.set_action("ground", np.ones(5))
    assert one_line(err) == "ground is not a valid robot name"
    with pytest.raises(ValueError) as err:
        sim.set_action("robot", np.ones(3))
    assert "expected action with 5 values but got action with 3 values for robot" in one_line(err)
    with pytest.raises(ValueError) as err:
        sim.set_action("robot", np.full(5, 2.0))
    assert "[0.6, 1.6]" in one_line(err)
    with pytest.raises(ValueError) as err:
        sim.object_pos_at_time(3, "robot")
    assert one_line(err) == "time 3 is outside valid range [0, 0]"
    with pytest.raises(TypeError):
        sim.pos_at_time(0.5)


def test_history_full_keeps_every_step_and_current_refuses_past_times():
    full = EvoSim(walker_world(), arch="cpu")
    current = EvoSim(walker_world(), arch="cpu", history="current")
    for t in range(6):
        for sim in (full, current):
            sim.set_action("robot", np.full(5, 0.6 + 0.2 * t))
            sim.step()
    np.testing.assert_array_equal(full.pos_at_time(6), current.pos_at_time(6))
    np.testing.assert_array_equal(full.pos_at_time(0), current.pos_at_time(0))
    assert not np.array_equal(full.pos_at_time(3), full.pos_at_time(6))
    with pytest.raises(ValueError) as err:
        current.object_vel_at_time(3, "robot")
    assert "time 3 is not kept" in one_line(err) and "history='full'" in str(err.value)


def test_an_unstable_step_is_reported_as_evogym_reports_it_and_must_be_reset():
    sim = EvoSim(walker_world(np.array([[2, 4]] * 7)), arch="cpu")
    flags = []
    for t in range(len(DATA["column_unstable"])):
        sim.set_action("robot", np.full(7, 0.6 if (t // 10) % 2 == 0 else 1.6))
        flags.append(sim.step())
    assert flags == DATA["column_unstable"].tolist() and flags[-1]
    assert sim.get_time() == int(DATA["column_time"])  # the unstable step does not count
    np.testing.assert_allclose(sim.object_pos_at_time(sim.get_time(), "robot"), DATA["column_pos"], atol=1e-6, rtol=0)
    with pytest.raises(RuntimeError) as err:
        sim.step()
    assert "went unstable" in one_line(err) and "reset()" in str(err.value)
    sim.reset()
    assert sim.get_time() == 0 and sim.step() is False


def test_worlds_the_kernel_does_not_simulate_are_refused():
    world = walker_world()
    world.add_from_array("robot2", np.array([[3]]), 10, 1)
    with pytest.raises(ValueError, match="exactly one robot"):
        EvoSim(world, arch="cpu")
    lonely = EvoWorld()
    lonely.add_from_array("robot", BODY, 0, 0)
    with pytest.raises(ValueError, match="besides the robot"):
        EvoSim(lonely, arch="cpu")


def test_batched_sim_equals_single_sims_bit_for_bit_and_resets_some_envs():
    rng = np.random.default_rng(0)
    actions = rng.uniform(0.6, 1.6, size=(12, 3, 5))
    batch = EvoSim(walker_world(), num_envs=3, arch="cpu")
    singles = [EvoSim(walker_world(), arch="cpu") for _ in range(3)]
    for t in range(12):
        batch.set_action("robot", actions[t])
        flags = batch.step()
        assert flags.shape == (3,) and not flags.any()
        for k, sim in enumerate(singles):
            sim.set_action("robot", actions[t, k])
            sim.step()
    np.testing.assert_array_equal(batch.get_time(), [12, 12, 12])
    for k, sim in enumerate(singles):
        np.testing.assert_array_equal(batch.object_pos_at_time(batch.get_time(), "robot")[k],
                                      sim.object_pos_at_time(12, "robot"))
        np.testing.assert_array_equal(batch.vel_at_time(batch.get_time())[k], sim.vel_at_time(12))
        assert batch.object_orientation_at_time(batch.get_time(), "robot")[k] == \
            sim.object_orientation_at_time(12, "robot")
    with pytest.raises(ValueError) as err:
        batch.set_action("robot", np.ones(5))
    assert "(3, 5)" in one_line(err)
    batch.reset(envs=np.array([False, True, False]))
    np.testing.assert_array_equal(batch.get_time(), [12, 0, 12])
    np.testing.assert_array_equal(batch.pos_at_time(batch.get_time())[1], singles[1].pos_at_time(0))
    np.testing.assert_array_equal(batch.pos_at_time(batch.get_time())[0], singles[0].pos_at_time(12))
    with pytest.raises(ValueError, match="not kept: env 0"):
        batch.pos_at_time(np.array([5, 0, 12]))


def test_viewer_draws_headless_and_refuses_a_window():
    sim = EvoSim(walker_world(), arch="cpu")
    viewer = EvoViewer(sim, resolution=(320, 160))
    viewer.track_objects("robot")
    frame = viewer.render("rgb_array")
    assert frame.shape == (160, 320, 3) and frame.dtype == np.uint8
    assert (frame != frame[0, 0]).any()  # something is drawn
    with pytest.raises(ValueError) as err:
        viewer.render("screen")
    assert "needs a window" in one_line(err)
    with pytest.raises(ValueError, match="box is not a valid object name"):
        viewer.track_objects("box")


class Walker(EvoGymBase):
    """A minimal custom env: the tutorial's observation."""

    def __init__(self, num_envs=None, render_mode=None):
        super().__init__(walker_world(), render_mode=render_mode, num_envs=num_envs)

    def observe(self):
        return np.concatenate((self.get_vel_com_obs("robot"), self.get_relative_pos_obs("robot"),
                               self.get_pos_com_obs("robot"), self.get_ort_obs("robot"),
                               self.get_floor_obs("robot", ["ground"], 2), self.get_ceil_obs("robot", ["ground"], 2)),
                              axis=-1)


def test_base_helpers_batched_equal_single_and_human_rendering_is_refused():
    with pytest.raises(ValueError) as err:
        Walker(render_mode="human")
    assert "render_mode='human' is not offered" in one_line(err)
    batch, single = Walker(num_envs=2), Walker()
    for t in range(8):
        a = np.full(5, 0.7 + 0.1 * t)
        batch.step({"robot": np.stack([a, a])})
        single.step({"robot": a})
    obs = batch.observe()
    assert obs.shape == (2, single.observe().shape[0])
    np.testing.assert_array_equal(obs[0], single.observe())
    np.testing.assert_array_equal(obs[1], single.observe())
    batch.reset(options={"envs": np.array([True, False])})
    np.testing.assert_array_equal(batch.get_time(), [0, 8])
