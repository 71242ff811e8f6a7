"""The NumPy reference of the manipulation tasks and BidirectionalWalker-v0
(`taichi_vox.envs.tasks.manipulation` declares them, with the thresholds in its ``RULES``, which
these functions read too).

Conventions: simulation units (0.1 per voxel). ``r`` is the robot's COM, ``o`` the task object's;
suffix 0 = at the step's start, 1 = at its end. BidirectionalWalker-v0: **call ``observe`` before
``outcome``** for a step, as EvoGym computes the observation before the reward: the observation
reports the goal index at the step's start, and ``outcome`` then advances ``state["goal"]`` in place.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from taichi_vox.envs.constants import BIWALK_REACHED, ROBOT_NAME as ROBOT, UNSTABLE_PENALTY
from taichi_vox.envs.tasks.manipulation import LAYOUTS, RULES, RewardRule, biwalk_init_state, catcher_init_state

from .base import Observation, ReferenceTask, StepView
from .sensing import assemble_observation, com, com_velocity, orientation, relative_positions


@dataclass(frozen=True)
class _Coms:
    """The COMs a manipulation reward reads, each (N,) per coordinate."""

    rx0: np.ndarray
    ry0: np.ndarray
    rx1: np.ndarray
    ry1: np.ndarray
    ox0: np.ndarray
    oy0: np.ndarray
    ox1: np.ndarray
    oy1: np.ndarray


def _coms(view: StepView, obj: str) -> _Coms:
    r0, r1 = com(view.before.pos[ROBOT]), com(view.after.pos[ROBOT])
    o0, o1 = com(view.before.pos[obj]), com(view.after.pos[obj])
    return _Coms(r0[:, 0], r0[:, 1], r1[:, 0], r1[:, 1], o0[:, 0], o0[:, 1], o1[:, 0], o1[:, 1])


def _below(height: np.ndarray, thresh, y1: np.ndarray, y0: np.ndarray, gain: float) -> np.ndarray:
    """EvoGym's 'fell below a height' term: gain * (y1 - y0) where height < thresh, else 0."""
    return np.where(height < thresh, gain * (y1 - y0), 0.0)


# ----------------------------------------------------------------------------- observations
def _obs_package(view: StepView, obj: str) -> Observation:
    """PackageBase.get_obs + rel: [v_r, o1 - r1, v_o, rel]."""
    after = view.after
    r1, o1 = com(after.pos[ROBOT]), com(after.pos[obj])
    return Observation(*assemble_observation(
        com_velocity(after.vel[ROBOT]), o1 - r1, com_velocity(after.vel[obj]), relative_positions(after.pos[ROBOT])))


def _obs_lift(view: StepView, obj: str) -> Observation:
    """[v_r, o1 - r1, v_o, ort_o, rel]."""
    after = view.after
    r1, o1 = com(after.pos[ROBOT]), com(after.pos[obj])
    return Observation(*assemble_observation(
        com_velocity(after.vel[ROBOT]), o1 - r1, com_velocity(after.vel[obj]),
        orientation(after.pos[obj], view.initial.pos[obj]), relative_positions(after.pos[ROBOT])))


def _obs_relative_first(view: StepView, obj: str) -> Observation:
    """Catcher-v0, BeamToppler-v0, BeamSlider-v0: [o1 - r1, v_r, v_o, ort_o, rel]."""
    after = view.after
    r1, o1 = com(after.pos[ROBOT]), com(after.pos[obj])
    return Observation(*assemble_observation(
        o1 - r1, com_velocity(after.vel[ROBOT]), com_velocity(after.vel[obj]),
        orientation(after.pos[obj], view.initial.pos[obj]), relative_positions(after.pos[ROBOT])))


def _reward_carrier_v0(c: _Coms, v):
    reward = (c.ox1 - c.ox0) * 0.5 + (c.rx1 - c.rx0) * 0.5
    return reward + _below(c.oy1, v["low_y"], c.oy1, c.oy0, 10.0)


def _reward_carrier_v1(c: _Coms, v):
    # EvoGym computes a package term 2 * (|4.85 - ox0| - |4.85 - ox1|) and then overwrites it
    reward = np.abs(v["target_x"] - c.rx0) - np.abs(v["target_x"] - c.rx1)
    thresh = np.where(c.ox1 > v["switch_x"], v["low_y_far"], v["low_y"])
    return reward + _below(c.oy1, thresh, c.oy1, c.oy0, 10.0)


def _reward_push(c: _Coms, v) -> np.ndarray:
    """PackageBase.get_reward with thresh_height 0."""
    reward = (c.ox1 - c.ox0) * 0.75 + (c.rx1 - c.rx0) * 0.5
    reward = reward + (np.abs(c.rx0 - c.ox0) - np.abs(c.rx1 - c.ox1))
    return reward + _below(c.oy1, v["low_y"], c.oy1, c.oy0, 10.0)


def _reward_thrower(c: _Coms, v):  # noqa: ARG001
    penalty = (c.rx0 - c.rx1) * 0.25
    penalty = np.where(c.rx1 < 0, -penalty, penalty)
    return c.ox1 - c.ox0 + penalty


def _reward_catcher(c: _Coms, v):
    reward = np.abs(c.rx0 - c.ox0) - np.abs(c.rx1 - c.ox1)
    return reward + _below(c.oy1, v["low_y"], c.oy1, c.oy0, 10.0)


def _reward_toppler(c: _Coms, v):  # noqa: ARG001
    reward = np.abs(c.ox0 - c.rx0) - np.abs(c.ox1 - c.rx1)
    reward = reward + np.abs(c.ox1 - c.ox0) * 1.0
    reward = reward + np.abs(c.oy1 - c.oy0) * 3.0
    return reward + (c.oy0 - c.oy1) * 10


def _reward_slider(c: _Coms, v):  # noqa: ARG001
    reward = np.abs(c.ox0 - c.rx0) - np.abs(c.ox1 - c.rx1)
    return reward + (c.ox1 - c.ox0) * 1.0  # EvoGym's goal: the beam left of x = 2 voxels


def _reward_lifter(c: _Coms, v):
    reward = (c.oy1 - c.oy0) * 10
    reward = reward + (np.abs(v["target_x"] - c.ox0) - np.abs(v["target_x"] - c.ox1)) * 10
    return reward + _below(c.ry1, v["low_y"], c.ry1, c.ry0, 20.0)


_REWARDS = {"carrier_v0": _reward_carrier_v0, "carrier_v1": _reward_carrier_v1, "push": _reward_push,
            "thrower": _reward_thrower, "catcher": _reward_catcher, "toppler": _reward_toppler,
            "slider": _reward_slider, "lifter": _reward_lifter}


def _manip_outcome(rule: RewardRule) -> Callable[[StepView], tuple[np.ndarray, np.ndarray]]:
    def outcome(view: StepView) -> tuple[np.ndarray, np.ndarray]:
        c = _coms(view, rule.task_object)
        v = rule.values
        reward = _REWARDS[rule.kind](c, v)
        unstable = np.asarray(view.unstable, dtype=bool)
        reward = np.where(unstable, reward - UNSTABLE_PENALTY, reward)
        terminated = unstable.copy()
        goal = None
        if "goal_x" in v:
            goal = c.rx1 > v["goal_x"]
        if "object_goal_x" in v:
            goal = c.ox1 < v["object_goal_x"]
        if goal is not None:
            reward = np.where(goal, reward + v["goal_bonus"], reward)
            terminated |= goal
        return reward, terminated
    return outcome


def _goal_x(state: dict, index: np.ndarray) -> np.ndarray:
    """Goal x (simulation units, EvoGym's ``x_goal * 0.1``) of goal `index` per environment."""
    goals = state["goals"]
    k = np.clip(index, 0, goals.shape[1] - 1)
    return np.take_along_axis(goals, k[:, None], axis=1)[:, 0] * 0.1


def _biwalk_observe(view: StepView) -> Observation:
    after = view.after
    index = np.asarray(view.state["goal"])  # at the step's start: observe runs before outcome
    gx = _goal_x(view.state, index)
    r1 = com(after.pos[ROBOT])
    return Observation(*assemble_observation(
        com_velocity(after.vel[ROBOT]), relative_positions(after.pos[ROBOT]), index.astype(np.float64),
        np.stack([gx, gx - r1[:, 0]], axis=1)))


def _biwalk_outcome(view: StepView) -> tuple[np.ndarray, np.ndarray]:
    """GoalBase.get_reward: evaluate the current goal; while it is reached, move to the next and
    evaluate that one with the same positions (the reward is the last evaluated goal's)."""
    state = view.state
    start = np.asarray(state["goal"]).copy()
    n_goals = np.asarray(state["n_goals"])
    x0, x1 = com(view.before.pos[ROBOT])[:, 0], com(view.after.pos[ROBOT])[:, 0]
    index = start.copy()
    reward = np.zeros(len(start))
    active = index < n_goals
    while active.any():
        gx = _goal_x(state, index)
        dist0, dist1 = np.abs(gx - x0), np.abs(gx - x1)
        reward = np.where(active, dist0 - dist1, reward)
        reached = active & (dist1 < BIWALK_REACHED)
        index = index + reached
        active = reached & (index < n_goals)
    done = index >= n_goals
    unstable = np.asarray(view.unstable, dtype=bool)
    reward = np.where(unstable, reward - UNSTABLE_PENALTY, reward)
    reward = np.where(done, reward + RULES["BidirectionalWalker-v0"].values["goal_bonus"], reward)
    state["goal"][...] = index
    return reward, unstable | done


_OBSERVE = {"package": _obs_package, "lift": _obs_lift, "relative_first": _obs_relative_first}

MANIPULATION_TASKS = {
    t: ReferenceTask(t, lambda view, _o=RULES[t].task_object, _fn=_OBSERVE[layout]: _fn(view, _o),
                     _manip_outcome(RULES[t]), catcher_init_state if t == "Catcher-v0" else None)
    for t, layout in LAYOUTS.items()
}
MANIPULATION_TASKS["BidirectionalWalker-v0"] = ReferenceTask("BidirectionalWalker-v0", _biwalk_observe,
                                                             _biwalk_outcome, biwalk_init_state)
