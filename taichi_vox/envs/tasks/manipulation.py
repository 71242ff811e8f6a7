"""EvoGym 2.0.0's object-manipulation tasks and BidirectionalWalker-v0 as batched `Task`s.

=======================  ============================  ===============
task id                  EvoGym class                  file
=======================  ============================  ===============
Carrier-v0               CarrySmallRect                manipulate.py
Carrier-v1               CarrySmallRectToTable         manipulate.py
Pusher-v0                PushSmallRect                 manipulate.py
Pusher-v1                PushSmallRectOnOppositeSide   manipulate.py
Thrower-v0               ThrowSmallRect                manipulate.py
Catcher-v0               CatchSmallRect                manipulate.py
BeamToppler-v0           ToppleBeam                    manipulate.py
BeamSlider-v0            SlideBeam                     manipulate.py
Lifter-v0                LiftSmallRect                 manipulate.py
BidirectionalWalker-v0   BiWalk                        multi_goal.py
=======================  ============================  ===============

Conventions: simulation units (0.1 per voxel). ``r`` is the robot's COM (mean of its points),
``o`` the task object's (``package`` or ``beam``); suffix 0 = at the step's start
(``view.before``), 1 = at its end (``view.after``); ``v_r``, ``v_o`` are COM velocities at the
end; ``ort_o`` is EvoGym's orientation estimate of the object (`sensing.orientation`, against
the reset state ``view.initial``); ``rel`` is the robot's points minus its COM, all x offsets
then all y offsets (2 n entries for n points). Every task also applies EvoGym's instability rule:
on an unstable step (``after == before``) the reward gets -3 and the episode terminates, before
the goal checks below (which still apply). Thresholds are EvoGym's expressions (``99 * 0.1``...).

Randomness (EvoGym draws from Python's global ``random``; here from the ``rng`` given to
``init_state``):

- Catcher-v0: the package/peg offset (dx, dy), dx in -6..4 and dy in 0..5, kept in
  ``state["offsets"]`` (N, 2); it changes the world, not the task functions: the simulation
  side places the package and pegs with `catcher_offsets(state, i)` and
  ``task_worlds.catcher_objects``.
- BidirectionalWalker-v0: the goal x positions (voxels), ``randrange(20, 50)`` drawn from x = 35
  until the summed distance reaches 100 voxels, kept in ``state["goals"]`` (N, 64) int (-1 past
  ``state["n_goals"]``; a fixed width so that rows of a resetting environment can be replaced by
  a fresh ``init_state`` row), with ``state["goal"]`` the current goal index. **Call
  ``observe`` before ``outcome`` for a step**, as EvoGym computes the observation before the
  reward: the observation reports the goal index (and goal) at the step's start, and
  ``outcome`` then advances ``state["goal"]`` in place.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..task_worlds import CATCHER_DX_RANGE, CATCHER_DY_RANGE
from .base import Observation, StepView, Task
from .sensing import VOXEL_SIZE, assemble_observation, com, com_velocity, orientation, relative_positions

ROBOT = "robot"
UNSTABLE_PENALTY = 3.0
GOAL_BONUS = 1.0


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


# ----------------------------------------------------------------------------- rewards
def _reward_carrier_v0(c: _Coms):
    reward = (c.ox1 - c.ox0) * 0.5 + (c.rx1 - c.rx0) * 0.5
    reward = reward + _below(c.oy1, 3.0 * VOXEL_SIZE, c.oy1, c.oy0, 10.0)
    return reward, c.rx1 > 99 * VOXEL_SIZE


def _reward_carrier_v1(c: _Coms):
    # EvoGym computes a package term 2 * (|4.85 - ox0| - |4.85 - ox1|) and then overwrites it
    reward = np.abs(40 * VOXEL_SIZE - c.rx0) - np.abs(40 * VOXEL_SIZE - c.rx1)
    thresh = np.where(c.ox1 > 20 * VOXEL_SIZE, 4.0 * VOXEL_SIZE, 6.0 * VOXEL_SIZE)
    reward = reward + _below(c.oy1, thresh, c.oy1, c.oy0, 10.0)
    return reward, None


def _push_reward(c: _Coms) -> np.ndarray:
    """PackageBase.get_reward with thresh_height 0."""
    reward = (c.ox1 - c.ox0) * 0.75 + (c.rx1 - c.rx0) * 0.5
    reward = reward + (np.abs(c.rx0 - c.ox0) - np.abs(c.rx1 - c.ox1))
    return reward + _below(c.oy1, 0.0 * VOXEL_SIZE, c.oy1, c.oy0, 10.0)


def _reward_pusher_v0(c: _Coms):
    return _push_reward(c), c.rx1 > 99 * 0.1


def _reward_pusher_v1(c: _Coms):
    return _push_reward(c), c.rx1 > 69 * VOXEL_SIZE


def _reward_thrower(c: _Coms):
    penalty = (c.rx0 - c.rx1) * 0.25
    penalty = np.where(c.rx1 < 0, -penalty, penalty)
    return c.ox1 - c.ox0 + penalty, None


def _reward_catcher(c: _Coms):
    reward = np.abs(c.rx0 - c.ox0) - np.abs(c.rx1 - c.ox1)
    return reward + _below(c.oy1, 5.0 * VOXEL_SIZE, c.oy1, c.oy0, 10.0), None


def _reward_toppler(c: _Coms):
    reward = np.abs(c.ox0 - c.rx0) - np.abs(c.ox1 - c.rx1)
    reward = reward + np.abs(c.ox1 - c.ox0) * 1.0
    reward = reward + np.abs(c.oy1 - c.oy0) * 3.0
    reward = reward + (c.oy0 - c.oy1) * 10
    return reward, c.ox1 < 2 * VOXEL_SIZE


def _reward_slider(c: _Coms):
    reward = np.abs(c.ox0 - c.rx0) - np.abs(c.ox1 - c.rx1)
    reward = reward + (c.ox1 - c.ox0) * 1.0
    return reward, c.ox1 < 2 * VOXEL_SIZE  # EvoGym: the same "beam left of x = 2 voxels" goal


def _reward_lifter(c: _Coms):
    reward = (c.oy1 - c.oy0) * 10
    goal = 5.5 * VOXEL_SIZE
    reward = reward + (np.abs(goal - c.ox0) - np.abs(goal - c.ox1)) * 10
    reward = reward + _below(c.ry1, 3 * VOXEL_SIZE, c.ry1, c.ry0, 20.0)
    return reward, None


def _manip_outcome(obj: str, rule: Callable) -> Callable[[StepView], tuple[np.ndarray, np.ndarray]]:
    def outcome(view: StepView) -> tuple[np.ndarray, np.ndarray]:
        reward, goal = rule(_coms(view, obj))
        unstable = np.asarray(view.unstable, dtype=bool)
        reward = np.where(unstable, reward - UNSTABLE_PENALTY, reward)
        terminated = unstable.copy()
        if goal is not None:
            reward = np.where(goal, reward + GOAL_BONUS, reward)
            terminated |= goal
        return reward, terminated
    return outcome


# ----------------------------------------------------------------------------- Catcher's offsets
def catcher_init_state(rng: np.random.Generator, n: int) -> dict:
    """Catcher-v0's per-environment offsets (N, 2) int: dx in -6..4, dy in 0..5 (ends included,
    as EvoGym's ``random.randint``), drawn from ``rng``."""
    (dx_lo, dx_hi), (dy_lo, dy_hi) = CATCHER_DX_RANGE, CATCHER_DY_RANGE
    dx = rng.integers(dx_lo, dx_hi + 1, size=n)
    dy = rng.integers(dy_lo, dy_hi + 1, size=n)
    return {"offsets": np.stack([dx, dy], axis=1).astype(np.int64)}


def catcher_offsets(state: dict, i: int) -> tuple[int, int]:
    """Environment i's Catcher-v0 (dx, dy), for ``task_worlds.task_world(..., catcher_offsets=)``."""
    dx, dy = state["offsets"][i]
    return int(dx), int(dy)


# ----------------------------------------------------------------------------- BidirectionalWalker-v0
BIWALK_START = 35  # voxels: where EvoGym's goal walk starts counting distance
BIWALK_RANGE = (20, 50)  # randrange(20, 50): 20..49
BIWALK_DISTANCE = 100  # voxels of summed goal-to-goal distance
BIWALK_REACHED = 2 * 0.1  # a goal is reached when the robot's COM is closer than this (x only)
BIWALK_MAX_GOALS = 64  # state width; about 10 goals are drawn on average


def biwalk_init_state(rng: np.random.Generator, n: int) -> dict:
    """Goals as EvoGym's ``set_random_goals(20, 50, 100)`` draws them, for n environments.

    Draws 64 candidates for every environment at once and keeps, per environment, the goals up
    to the first whose summed distance from x = 35 reaches 100 voxels."""
    lo, hi = BIWALK_RANGE
    width = BIWALK_MAX_GOALS
    draws = rng.integers(lo, hi, size=(n, width))
    while True:  # an environment whose goals do not reach 100 voxels in 64 draws redraws them
        prev = np.concatenate([np.full((n, 1), BIWALK_START), draws[:, :-1]], axis=1)
        reached = np.cumsum(np.abs(draws - prev), axis=1) >= BIWALK_DISTANCE
        short = ~reached.any(axis=1)
        if not short.any():
            break
        draws[short] = rng.integers(lo, hi, size=(int(short.sum()), width))
    n_goals = reached.argmax(axis=1) + 1
    goals = np.where(np.arange(width)[None, :] < n_goals[:, None], draws, -1)
    return {"goals": goals.astype(np.int64), "n_goals": n_goals.astype(np.int64),
            "goal": np.zeros(n, dtype=np.int64)}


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
    reward = np.where(done, reward + GOAL_BONUS, reward)
    state["goal"][...] = index
    return reward, unstable | done


# ----------------------------------------------------------------------------- registry
_PACKAGE_OBS = "[v_r (2), o1 - r1 (2), v_o (2), rel (2n)]"
_LIFT_OBS = "[v_r (2), o1 - r1 (2), v_o (2), ort_o (1), rel (2n)]"
_CATCH_OBS = "[o1 - r1 (2), v_r (2), v_o (2), ort_o (1), rel (2n)]"
_BELOW = "+ 10 (o_y1 - o_y0) if o_y1 < {h}"


def _table(task_id, obj, obs, size, reward, done) -> str:
    return (f"{task_id} (object: {obj})\n"
            f"  observation  {obs}  size {size}\n"
            f"  reward       {reward}; -3 if unstable\n"
            f"  terminated   unstable{'; ' + done if done else ''}")


_SPECS = (
    ("Carrier-v0", "package", _obs_package, 6, _reward_carrier_v0,
     "0.5 (o_x1 - o_x0) + 0.5 (r_x1 - r_x0) " + _BELOW.format(h="0.3") + "; +1 at the goal",
     "r_x1 > 99 * 0.1 (goal)"),
    ("Carrier-v1", "package", _obs_package, 6, _reward_carrier_v1,
     "|4.0 - r_x0| - |4.0 - r_x1| " + _BELOW.format(h="(0.4 if o_x1 > 2.0 else 0.6)")
     + " (EvoGym's package-to-4.85 term is computed and overwritten)", ""),
    ("Pusher-v0", "package", _obs_package, 6, _reward_pusher_v0,
     "0.75 (o_x1 - o_x0) + 0.5 (r_x1 - r_x0) + |r_x0 - o_x0| - |r_x1 - o_x1| " + _BELOW.format(h="0")
     + "; +1 at the goal", "r_x1 > 99 * 0.1 (goal)"),
    ("Pusher-v1", "package", _obs_package, 6, _reward_pusher_v1,
     "as Pusher-v0; +1 at the goal", "r_x1 > 69 * 0.1 (goal)"),
    ("Thrower-v0", "package", _obs_package, 6, _reward_thrower,
     "o_x1 - o_x0 + p, p = 0.25 (r_x0 - r_x1), negated when r_x1 < 0", ""),
    ("Catcher-v0", "package", _obs_relative_first, 7, _reward_catcher,
     "|r_x0 - o_x0| - |r_x1 - o_x1| " + _BELOW.format(h="0.5"), ""),
    ("BeamToppler-v0", "beam", _obs_relative_first, 7, _reward_toppler,
     "|o_x0 - r_x0| - |o_x1 - r_x1| + |o_x1 - o_x0| + 3 |o_y1 - o_y0| + 10 (o_y0 - o_y1); +1 at the goal",
     "o_x1 < 2 * 0.1 (goal)"),
    ("BeamSlider-v0", "beam", _obs_relative_first, 7, _reward_slider,
     "|o_x0 - r_x0| - |o_x1 - r_x1| + (o_x1 - o_x0); +1 at the goal",
     "o_x1 < 2 * 0.1 (goal, as EvoGym: the beam left of x = 2 voxels although the reward pays +x)"),
    ("Lifter-v0", "package", _obs_lift, 7, _reward_lifter,
     "10 (o_y1 - o_y0) + 10 (|0.55 - o_x0| - |0.55 - o_x1|) + 20 (r_y1 - r_y0) if r_y1 < 0.3", ""),
)


def _size(head: int) -> Callable[[int, int], int]:
    def observation_size(robot_points: int, n_actuators: int = 0) -> int:  # noqa: ARG001
        return head + 2 * int(robot_points)
    return observation_size


def _manip_task(task_id, obj, obs_fn, head, rule, reward_doc, done_doc) -> Task:
    return Task(
        task_id=task_id,
        observe=lambda view, _obj=obj, _fn=obs_fn: _fn(view, _obj),
        outcome=_manip_outcome(obj, rule),
        observation_size=_size(head),
        init_state=catcher_init_state if task_id == "Catcher-v0" else None,
        description=_table(task_id, obj, {_obs_package: _PACKAGE_OBS, _obs_lift: _LIFT_OBS,
                                          _obs_relative_first: _CATCH_OBS}[obs_fn],
                           f"{head} + 2n", reward_doc, done_doc),
    )


MANIPULATION_TASKS: dict[str, Task] = {spec[0]: _manip_task(*spec) for spec in _SPECS}
MANIPULATION_TASKS["BidirectionalWalker-v0"] = Task(
    task_id="BidirectionalWalker-v0",
    observe=_biwalk_observe,
    outcome=_biwalk_outcome,
    observation_size=_size(5),
    init_state=biwalk_init_state,
    description=(
        "BidirectionalWalker-v0 (goals g_k, voxels; k = goal index at the step's start)\n"
        "  observation  [v_r (2), rel (2n), k (1), 0.1 g_k, 0.1 g_k - r_x1]  size 5 + 2n\n"
        "  reward       |0.1 g - r_x0| - |0.1 g - r_x1| for the last goal evaluated (a goal with\n"
        "               |0.1 g - r_x1| < 0.2 is passed and the next one evaluated too); -3 if unstable;\n"
        "               +1 when the last goal is passed\n"
        "  terminated   unstable; all goals passed"),
)

__all__ = ["MANIPULATION_TASKS", "biwalk_init_state", "catcher_init_state", "catcher_offsets"]
