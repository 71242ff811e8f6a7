"""A robot that overlaps the world is refused, with EvoGym's message, by every entry point:
gymnasium.make / make_vec, evaluate, rollout_points, EvoWorld and the CLI all come through
`envs.placement` (BatchSimulation.from_bodies, task_world, EvoWorld.add_object)."""
import gymnasium as gym
import numpy as np
import pytest
from click.testing import CliRunner

import taichi_vox
from taichi_vox import EvoWorld, cli, evaluate
from taichi_vox.envs.placement import OVERLAP, world_cells
from taichi_vox.envs.world_file import WorldSpec
from taichi_vox.envs.worlds import get_world, task_world_model, world_from_spec
from taichi_vox.evaluation import rollout_points

ROBOT_OVERLAP = OVERLAP.format(name="robot")


def refused(call) -> str:
    with pytest.raises(ValueError) as err:
        call()
    text = str(err.value)
    assert text.startswith(ROBOT_OVERLAP) and "\n" not in text, text
    return text


def test_make_and_make_vec_refuse_carriers_package_inside_the_robot():
    assert "object(s) 'package'" in refused(lambda: gym.make("taichi_vox/Carrier-v0", body=np.full((7, 7), 3)))
    refused(lambda: gym.make_vec("taichi_vox/Carrier-v0", num_envs=2, vectorization_mode="vector_entry_point",
                                 body=np.full((7, 7), 3)))


def test_evaluate_refuses_instead_of_returning_a_fitness():
    refused(lambda: evaluate([np.full((7, 7), 3)], env="Carrier-v0"))
    refused(lambda: evaluate([np.full((6, 6), 3)], env="Climber-v0"))
    refused(lambda: evaluate([np.full((5, 5), 3), np.full((6, 6), 3)], env="Climber-v0", steps=5))


def test_rollout_points_refuses_a_world_whose_box_sits_on_the_robots_cell():
    spec = WorldSpec("boxed")
    spec.add_from_array("ground", np.full((1, 20), 5), 0, 0)
    spec.add_from_array("box", np.array([[1]]), 2, 1)
    world = world_from_spec(spec, robot_origin=(1, 1))
    text = refused(lambda: rollout_points([np.array([[3, 3]])], world, np.ones((1, 3, 2))))
    assert "(2, 1)" in text  # names the taken cell


def test_evoworld_refuses_the_robot_as_evogym_does():
    world = EvoWorld()
    world.add_from_array("ground", np.full((1, 10), 5), 0, 0)
    with pytest.raises(ValueError, match=ROBOT_OVERLAP):
        world.add_from_array("robot", np.full((2, 2), 3), 3, 0)


def test_the_cli_refuses_with_evogyms_message(tmp_path):
    path = tmp_path / "wide.npy"
    np.save(path, np.full((8, 8), 3))
    res = CliRunner().invoke(cli.main, ["ppo", "--env", "Climber-v0", "--body", str(path), "--timesteps", "100",
                                        "--out", str(tmp_path / "out")])
    assert res.exit_code != 0 and ROBOT_OVERLAP in res.output and "Traceback" not in res.output
    res = CliRunner().invoke(cli.main, ["evolve", "--env", "Climber-v0", "--size", "6", "--controller", "fixed",
                                        "--out", str(tmp_path / "e")])
    assert res.exit_code != 0 and ROBOT_OVERLAP in res.output


def test_bodies_that_fit_still_run_and_catchers_placements_count():
    assert np.isfinite(evaluate([np.full((5, 5), 3)], env="Climber-v0", steps=3).fitness).all()
    # Catcher-v0's package moves per episode: every placement's cells are the world's
    every = world_cells(task_world_model("Catcher-v0"))
    one = world_cells(task_world_model("Catcher-v0", (0, 0)))
    assert one.keys() < every.keys()
    assert set(every.values()) == {"ground", "package", "peg1", "peg2"}
    assert dict(world_cells(get_world("walker"))) == {(x, 0): "ground" for x in range(100)}
    assert taichi_vox.EvoWorld is EvoWorld
