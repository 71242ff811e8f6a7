"""A registered task whose reward is a weighted sum of catalogue terms and a Taichi term
(examples/evogym_tutorial/envs/simple_env_kernel.py: SimpleWalkerSteady-v0, dx - 0.2 dy + 0.5
collapse): it equals the weighted sum of single-term runs, its Taichi term equals a NumPy
reference from the recorded points, it steps through make_vec, and bad terms are one line each.
The sum compiles one kernel variant of its own, shared by every test here (the CLI's included:
tests/cli/test_cli_custom_task.py)."""
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import taichi as ti

from taichi_vox import evaluate, register_task
from taichi_vox.evaluation import record_trajectory

ROOT = Path(__file__).resolve().parents[2]
TUTORIAL = ROOT / "examples" / "evogym_tutorial"
WORLD = TUTORIAL / "world_data" / "simple_walker_env.json"
BODY = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
STEPS = 100
WEIGHTS = {"dx": 1.0, "dy": -0.2, "collapse": 0.5}


@pytest.fixture(scope="module")
def tasks():
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(TUTORIAL))
        import envs.simple_env_kernel as kernel_tasks  # registers both tutorial kernel tasks

        yield kernel_tasks


@pytest.fixture(scope="module")
def actions():
    return np.random.default_rng(11).uniform(0.6, 1.6, size=(STEPS, BODY.size - 3))


@pytest.fixture(scope="module")
def dy_task():
    return register_task("SteadyDyTerm-v0", str(WORLD), (1, 1), ("vel", "rel"), "dy",
                         terminations={"goal_x": 2.8, "goal_bonus": 1.0}, max_episode_steps=500)


def test_the_sum_is_the_weighted_sum_of_single_term_runs_and_the_taichi_term_its_numpy_reference(tasks, actions,
                                                                                                  dy_task):
    steady = evaluate([BODY], env=tasks.SIMPLE_WALKER_STEADY, controller=actions[None], steps=STEPS)
    dx = evaluate([BODY], env=tasks.SIMPLE_WALKER_KERNEL, controller=actions[None], steps=STEPS)
    dy = evaluate([BODY], env=dy_task, controller=actions[None], steps=STEPS)
    assert not steady.unstable[0] and not steady.reached_goal[0] and steady.steps[0] == STEPS
    robot, _, _ = record_trajectory(BODY, env=tasks.SIMPLE_WALKER_STEADY, controller=actions[None], steps=STEPS)
    com = robot.mean(axis=1)  # (T+1, 2): the COM after every step (unit masses)
    np.testing.assert_allclose([dx.fitness[0], dy.fitness[0]], com[-1] - com[0], atol=1e-9, rtol=0)
    height = robot[:, :, 1].max(axis=1) - robot[:, :, 1].min(axis=1)
    collapse = np.minimum(np.diff(height), 0.0).sum()  # the Taichi term's NumPy twin, step by step
    assert collapse < -1e-3  # the term is exercised, not a sum of zeros
    want = WEIGHTS["dx"] * dx.fitness[0] + WEIGHTS["dy"] * dy.fitness[0] + WEIGHTS["collapse"] * collapse
    assert steady.fitness[0] == pytest.approx(want, abs=1e-9)


def test_the_sum_steps_through_make_vec_as_evaluate_scores_it(tasks, actions):
    steady = evaluate([BODY], env=tasks.SIMPLE_WALKER_STEADY, controller=actions[None], steps=STEPS)
    vec = gym.make_vec("taichi_vox/SimpleWalkerSteady-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       body=BODY)
    vec.reset(seed=0)
    total = np.zeros(2)
    for a in actions:
        _, r, term, trunc, _ = vec.step(np.stack([a, a]))
        assert not term.any() and not trunc.any()
        total += r
    vec.close()
    np.testing.assert_allclose(total, steady.fitness[0], atol=1e-9, rtol=0)


@ti.func
def not_compiling(robot_start, robot_end, object_start, object_end):
    return robot_end.speed - undefined_name  # noqa: F821 - the point of the test


@ti.func
def a_vector(robot_start, robot_end, object_start, object_end):
    return robot_end.com


@ti.func
def two_arguments(robot_start, robot_end):
    return robot_end.height


def plain_python(robot_start, robot_end, object_start, object_end):
    return 0.0


@pytest.mark.parametrize("reward, words", [
    ({"speed": 1.0}, "unknown reward term 'speed'; the catalogue: dx, dy"),
    ({"dx": "a lot"}, "reward term 'dx' has weight 'a lot'; a weight is a finite non-zero number"),
    ({"dx": float("nan")}, "reward term 'dx' has weight nan"),
    ({"dx": 0.0}, "reward term 'dx' has weight 0.0"),
    ({"dx": True}, "reward term 'dx' has weight True"),
    ({"biwalk": 1.0}, "unknown reward term 'biwalk'"),
    ({plain_python: 1.0}, "reward term 'plain_python' is a Python function, not a Taichi function: decorate it"),
    ({two_arguments: 1.0}, "reward term 'two_arguments' takes (robot_start, robot_end); a term takes (robot_start, "
                           "robot_end, object_start, object_end)"),
    ({not_compiling: 1.0}, "reward term 'not_compiling' does not compile as func(robot_start, robot_end, "
                           "object_start, object_end) -> scalar: "),
    ({"dx": 1.0, a_vector: 2.0}, "reward term 'a_vector' does not compile"),
    ({}, "reward must be a term name, a Taichi function or a mapping"),
])
def test_a_bad_reward_term_is_one_line_naming_it(reward, words):
    with pytest.raises(ValueError) as err:
        register_task("BadTerm-v0", str(WORLD), (1, 1), ("vel",), reward)
    assert words in str(err.value) and "\n" not in str(err.value), str(err.value)
    assert "taichi_vox/BadTerm-v0" not in gym.registry  # nothing half-registered


def test_a_task_id_needs_a_name_and_a_version():
    with pytest.raises(ValueError, match="task_id must be a name and a version such as MyWalker-v0"):
        register_task("my walker", str(WORLD), (1, 1), ("vel",), "dx")


def test_load_env_module_finds_the_tasks_of_a_module_imported_already(tasks):
    from taichi_vox.envs.tasks.registry import CUSTOM_TASK_SOURCES
    from taichi_vox.evogym_api.tasks import load_env_module

    ids = ("SimpleWalkerKernel-v0", "SimpleWalkerSteady-v0")
    assert load_env_module("envs.simple_env_kernel") == ids  # by module name: not run a second time
    path = str((TUTORIAL / "envs" / "simple_env_kernel.py").resolve())
    assert load_env_module(path) == ids and CUSTOM_TASK_SOURCES["SimpleWalkerSteady-v0"] == path
