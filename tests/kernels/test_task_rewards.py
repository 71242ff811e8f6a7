"""In-kernel ("fused") task rewards against the host task functions (the verified reference).

For every fused task, the episode return the kernel accumulates (fixed controller, and seeded
open-loop actions) equals the sum of the rewards the NumPy reference computes from the points
(`reference.host_env.HostVectorEnv`), step for step, and the episodes end at the same step. Episodes are short (the tasks' goals are far away), so the termination rules are
checked on locomotion specs whose thresholds are moved next to the start.
"""
from dataclasses import replace

import numpy as np
import pytest

from taichi_vox.controllers.constants import OFFSET_SHIFT
from reference.host_env import HostVectorEnv
from reference.tasks import LOCOMOTION_TASKS, ReferenceTask
from reference.tasks.locomotion import observe, outcome
from taichi_vox.envs.tasks.locomotion import LOCOMOTION_SPECS, reward_rule
from taichi_vox.evaluation import evaluate, simulate
from taichi_vox.kernels.layout import DECISION_PERIOD
from taichi_vox.kernels.rewards import FUSED_TASKS, NOT_FUSED, compile_rule

STEPS = 40
TOL = 1e-12
BODIES = [
    np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
    np.array([[4, 2, 3], [1, 0, 4]]),
]


def fixed_actions(n_act: int, steps: int) -> np.ndarray:
    """The fixed controller's multipliers as an action sequence: 1 + (s - 0.4), s = 0 at even
    decisions (every 5 env steps) and 1 at odd ones."""
    s = (np.arange(steps) // DECISION_PERIOD) % 2
    return np.repeat((1.0 + (s.astype(np.float64) - OFFSET_SHIFT))[:, None], n_act, axis=1)


def host_returns(task, bodies, actions: np.ndarray, steps: int):
    """Per environment: the sum of the NumPy reference's rewards and the episode length."""
    custom = None if isinstance(task, str) else task
    env = HostVectorEnv(task if custom is None else task.task_id, bodies, max_episode_steps=steps, task=custom)
    env.reset(seed=0)
    total = np.zeros(len(bodies))
    length = np.zeros(len(bodies), dtype=int)
    running = np.ones(len(bodies), dtype=bool)
    for t in range(steps):
        _, _, reward, term, trunc = env.step(actions[:, t, :int(env._n_actuators.max())])
        total = np.where(running, total + reward, total)
        length = np.where(running, t + 1, length)
        running &= ~(term | trunc)
        if not running.any():
            break
    return total, length


def both_controllers(task_id, bodies, steps, rules="auto", seed=0):
    """(kernel return, kernel steps, host return, host steps) with the fixed controller and
    with seeded uniform open-loop actions, for the same bodies."""
    n_act = max(int((b >= 3).sum()) for b in bodies)
    fixed = np.repeat(fixed_actions(n_act, steps)[None], len(bodies), axis=0)
    rng = np.random.default_rng(seed)
    open_loop = rng.uniform(0.6, 1.6, size=(len(bodies), steps, n_act))
    host_task = task_id if rules == "auto" else rules[1]
    kernel_rules = "auto" if rules == "auto" else rules[0]
    env = task_id if isinstance(task_id, str) else task_id.task_id
    out = []
    for controller, actions in (("fixed", fixed), (open_loop, open_loop)):
        res, _ = simulate(bodies, env=env, controller=controller, steps=steps, arch="cpu", task=kernel_rules)
        h_ret, h_len = host_returns(host_task, bodies, actions, steps)
        out.append((res.episode_return, res.steps, h_ret, h_len))
    return out


@pytest.mark.parametrize("task_id", sorted(set(FUSED_TASKS) - set(NOT_FUSED)))
def test_fused_return_equals_the_host_rewards(task_id):
    rules = "auto" if task_id not in ("Walker-v0", "BridgeWalker-v0") else (FUSED_TASKS[task_id], task_id)
    for k_ret, k_len, h_ret, h_len in both_controllers(task_id, BODIES, STEPS, rules):
        np.testing.assert_array_equal(k_len, h_len)
        np.testing.assert_allclose(k_ret, h_ret, rtol=0, atol=TOL)


def _moved_spec_task(spec):
    return ReferenceTask(spec.task_id, lambda v, s=spec: observe(s, v), lambda v, s=spec: outcome(s, v),
                         LOCOMOTION_TASKS[spec.task_id].init_state)


@pytest.mark.parametrize("task_id,change", [
    ("UpStepper-v0", dict(goal_x=0.258, goal_bonus=2.0)),     # the robot's COM passes x = 0.258
    ("Climber-v0", dict(goal_y=0.21, goal_bonus=1.0)),        # or rises past y = 0.21
    ("GapJumper-v0", dict(fall_y=0.695)),                     # or sinks below y = 0.695
    ("Hurdler-v0", dict(flip=(0.01, 6.2))),                   # or turns at all
    ("Flipper-v0", dict(min_x=6.149)),                        # or moves left of x = 6.149 (the
    # 2x3 body starts with its COM at x = 6.15 exactly: a threshold there is a tie that rounding decides)
])
def test_termination_rules_end_the_episode_at_the_host_step(task_id, change):
    spec = replace(LOCOMOTION_SPECS[task_id], **change)
    rules = (compile_rule(task_id, reward_rule(spec)), _moved_spec_task(spec))
    ended = False
    for k_ret, k_len, h_ret, h_len in both_controllers(task_id, BODIES, 60, rules, seed=3):
        np.testing.assert_array_equal(k_len, h_len)
        np.testing.assert_allclose(k_ret, h_ret, rtol=0, atol=TOL)
        ended |= bool((k_len < 60).any())
    assert ended, f"{task_id}: no episode ended by the moved rule {change}"


def test_fitness_is_the_episode_return_and_the_paper_worlds_keep_theirs():
    res = evaluate(BODIES, env="Climber-v0", controller="fixed", steps=10, arch="cpu")
    assert res.task == "Climber-v0"
    np.testing.assert_array_equal(res.fitness, res.episode_return)
    for env in ("walker", "Walker-v0", "BridgeWalker-v0"):
        res = evaluate(BODIES, env=env, controller="fixed", steps=10, arch="cpu")
        assert res.task is None and res.episode_return is None
        np.testing.assert_allclose(res.fitness, res.dx - 0.05 * 2 + 5.0, atol=1e-12)


def test_default_episode_is_the_task_limit():
    res = evaluate(BODIES[:1], env="Thrower-v0", controller="fixed", arch="cpu")
    assert res.steps[0] <= 300


@pytest.mark.parametrize("task_id", sorted(NOT_FUSED))
def test_tasks_not_fused_are_refused_with_a_reason(task_id):
    with pytest.raises(ValueError, match=task_id) as err:
        evaluate(BODIES, env=task_id, controller="fixed", steps=5, arch="cpu")
    assert "\n" not in str(err.value)


COLUMN = np.array([[2, 4]] * 7)  # goes unstable under a 0.6/1.6 wave of period 10 (step ~45)


@pytest.mark.parametrize("task_id", ["Pusher-v0", "BeamToppler-v0", "UpStepper-v0"])
def test_unstable_step_costs_3_and_ends_the_episode_as_on_the_host(task_id):
    steps = 80
    wave = np.where((np.arange(steps) // 10) % 2 == 0, 0.6, 1.6)[None, :, None] * np.ones((1, 1, 7))
    res, _ = simulate([COLUMN], env=task_id, controller=wave, steps=steps, arch="cpu")
    h_ret, h_len = host_returns(task_id, [COLUMN], wave, steps)
    assert res.unstable[0] and res.steps[0] < steps
    np.testing.assert_array_equal(res.steps, h_len)
    np.testing.assert_allclose(res.episode_return, h_ret, rtol=0, atol=TOL)
