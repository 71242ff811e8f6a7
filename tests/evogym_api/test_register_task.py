"""`taichi_vox.register_task`: EvoGym's tutorial walker task from the kernel's catalogue
(examples/evogym_tutorial/envs/simple_env_kernel.py) gives the tutorial env's values in
simulation units (x 0.1), through gymnasium.make, make_vec and evaluate; every unknown name
is one line naming it and the catalogue."""
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from taichi_vox import EvoWorld, evaluate, register_task
from taichi_vox.envs.placement import OVERLAP
from taichi_vox.envs.tasks.base import ObsPart

ROOT = Path(__file__).resolve().parents[2]
TUTORIAL = ROOT / "examples" / "evogym_tutorial"
WORLD = TUTORIAL / "world_data" / "simple_walker_env.json"
BODY = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
VOXEL = 0.1


@pytest.fixture
def tutorial(monkeypatch):
    monkeypatch.chdir(TUTORIAL)
    monkeypatch.syspath_prepend(str(TUTORIAL))
    import envs  # noqa: F401  (registers taichi_vox/SimpleWalkerKernel-v0)
    from envs.simple_env import SimpleWalkerEnvClass
    from envs.simple_env_kernel import SIMPLE_WALKER_KERNEL

    return SimpleWalkerEnvClass, SIMPLE_WALKER_KERNEL


def test_kernel_task_is_the_tutorial_env_in_simulation_units(tutorial):
    Single, task = tutorial
    python_env = Single(BODY)
    kernel_env = gym.make("taichi_vox/SimpleWalkerKernel-v0", body=BODY)
    rng = np.random.default_rng(5)
    py_obs, _ = python_env.reset()
    k_obs, _ = kernel_env.reset(seed=0)
    np.testing.assert_allclose(k_obs, VOXEL * py_obs, atol=1e-9, rtol=0)
    py_total = k_total = 0.0
    actions = rng.uniform(0.6, 1.6, size=(100, BODY.size - 3))
    for a in actions:
        py_obs, py_r, py_done, _, _ = python_env.step(a)
        k_obs, k_r, k_done, k_trunc, _ = kernel_env.step(a)
        np.testing.assert_allclose(k_obs[2:], VOXEL * py_obs[2:], atol=1e-7, rtol=0)
        np.testing.assert_allclose(k_obs[:2], VOXEL * py_obs[:2], atol=1e-6, rtol=1e-9)
        assert abs(k_r - VOXEL * py_r) < 1e-7 and k_done == py_done and not k_trunc
        py_total, k_total = py_total + py_r, k_total + k_r
    scored = evaluate([BODY], env=task, controller=actions[None], steps=100)
    assert scored.fitness[0] == pytest.approx(k_total, abs=1e-9)
    vec = gym.make_vec("taichi_vox/SimpleWalkerKernel-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       body=BODY)
    assert vec.reset()[0].shape == (3, 74)


def test_a_body_overlapping_the_tasks_world_is_refused():
    sunk = register_task("SunkWalker-v0", EvoWorld.from_json(str(WORLD)), (1, 0), ("vel",), "dx")  # in the ground
    with pytest.raises(ValueError, match=OVERLAP.format(name="robot")):
        evaluate([BODY], env=sunk)
    with pytest.raises(ValueError, match=OVERLAP.format(name="robot")):
        gym.make("taichi_vox/SunkWalker-v0", body=BODY)


@pytest.mark.parametrize("kwargs, words", [
    (dict(reward="speed"), "unknown reward term 'speed'; the catalogue: dx, dy"),
    (dict(observation=("vel", "heading")), "unknown observation part 'heading'; the catalogue: vel, ort"),
    (dict(terminations={"goal_z": 1.0}), "unknown termination term(s) ['goal_z']"),
    (dict(reward={"dx": 1.0, "dy": float("inf")}), "reward term 'dy' has weight inf"),
    (dict(observation=(ObsPart("floor", terrain=("lava",), sight_dist=2),)), "reads object 'lava'"),
    (dict(task_id="Walker-v0"), "Walker-v0 is a built-in task"),
])
def test_unknown_names_are_one_line_naming_them(kwargs, words):
    args = dict(task_id="Bad-v0", world=str(WORLD), robot_origin=(1, 1), observation=("vel", "rel"), reward="dx")
    args.update(kwargs)
    with pytest.raises(ValueError) as err:
        register_task(**args)
    assert words in str(err.value) and "\n" not in str(err.value)
    assert "taichi_vox/Bad-v0" not in gym.registry  # nothing half-registered
