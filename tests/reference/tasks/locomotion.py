"""The NumPy reference of the locomotion tasks (`taichi_vox.envs.tasks.locomotion` declares
them): EvoGym's observation and step reward of each `LocomotionSpec`, term by term in EvoGym's
order. Flipper-v0 keeps its flip counter in ``view.state["num_flips"]`` (zeroed at resets by
its ``init_state``), updated in place by ``outcome``."""
from __future__ import annotations

import math

import numpy as np

from taichi_vox.envs.constants import FALL_PENALTY, ROBOT_NAME as ROBOT, UNSTABLE_PENALTY
from taichi_vox.envs.tasks.locomotion import LOCOMOTION_SPECS, LocomotionSpec

from .base import Observation, ReferenceTask, StepView
from .sensing import (
    assemble_observation, ceiling_distances, com, com_velocity, floor_distances, orientation, relative_positions,
)


def _robot(snap) -> np.ndarray:
    return snap.pos[ROBOT]


def observe(spec: LocomotionSpec, view: StepView) -> Observation:
    """EvoGym's observation of `spec`'s task after the step (or at reset) in `view`."""
    after = _robot(view.after)
    parts = []
    for part in spec.parts:
        if part == "vel":
            parts.append(com_velocity(view.after.vel[ROBOT]))
        elif part == "ort":
            parts.append(orientation(after, _robot(view.initial))[:, None])
        elif part == "rel":
            parts.append(relative_positions(after))
        else:
            terrain = [view.after.pos[name] for name in part.terrain]
            fn = floor_distances if part.kind == "floor" else ceiling_distances
            parts.append(fn(after, terrain, part.sight_dist))
    values, valid = assemble_observation(*parts)
    return Observation(values=values, valid=valid)


def outcome(spec: LocomotionSpec, view: StepView) -> tuple[np.ndarray, np.ndarray]:
    """EvoGym's (reward, terminated) of `spec`'s task for the step in `view`, term by term in
    EvoGym's order. Flipper-v0 updates ``view.state["num_flips"]`` in place."""
    c0 = com(_robot(view.before))
    c1 = com(_robot(view.after))
    if spec.reward == "dx":
        reward = c1[:, 0] - c0[:, 0]
    elif spec.reward == "dy":
        reward = c1[:, 1] - c0[:, 1]
    elif spec.reward == "climb2":
        reward = (c1[:, 1] - c0[:, 1]) + (c1[:, 0] - c0[:, 0]) * 0.2
    elif spec.reward == "jump":
        reward = (c1[:, 1] - c0[:, 1]) * 10 - np.abs(c1[:, 0] - c0[:, 0]) * 5
    elif spec.reward == "balance":
        tx, ty = spec.balance_target
        reward = np.abs(tx - c0[:, 0]) - np.abs(tx - c1[:, 0])
        reward = reward + (np.abs(ty - c0[:, 1]) - np.abs(ty - c1[:, 1]))
    elif spec.reward == "flip":
        init = _robot(view.initial)
        o0 = orientation(_robot(view.before), init)
        o1 = orientation(_robot(view.after), init)
        flips = np.asarray(view.state["num_flips"])
        unrolled0 = flips * 2 * math.pi + o0
        new_flips = flips - ((o0 < math.pi / 3) & (o1 > 5 * math.pi / 3)) \
            + ((o0 > 5 * math.pi / 3) & (o1 < math.pi / 3))
        unrolled1 = new_flips * 2 * math.pi + o1
        reward = unrolled1 - unrolled0
        view.state["num_flips"][...] = new_flips
    else:  # pragma: no cover - specs are fixed above
        raise ValueError(spec.reward)
    unstable = np.asarray(view.unstable, dtype=bool)
    reward = np.where(unstable, reward - UNSTABLE_PENALTY, reward)
    done = unstable.copy()
    if spec.goal_x is not None:
        hit = c1[:, 0] > spec.goal_x
        done |= hit
        reward = np.where(hit, reward + spec.goal_bonus, reward)
    if spec.goal_y is not None:
        hit = c1[:, 1] > spec.goal_y
        done |= hit
        reward = np.where(hit, reward + spec.goal_bonus, reward)
    if spec.fall_y is not None:
        fell = c1[:, 1] < spec.fall_y
        done |= fell
        reward = np.where(fell, reward - FALL_PENALTY, reward)
    if spec.flip is not None:
        ort = orientation(_robot(view.after), _robot(view.initial))
        lo, hi = spec.flip
        flipped = (ort > lo) & (ort < hi)
        done |= flipped
        reward = np.where(flipped, reward - FALL_PENALTY, reward)
    if spec.min_x is not None:
        done |= c1[:, 0] < spec.min_x
    return reward, done


def _flip_state(rng, n):  # noqa: ARG001 - Flipper's counter, not random
    return {"num_flips": np.zeros(n, dtype=np.int64)}


LOCOMOTION_TASKS = {
    t: ReferenceTask(t, lambda view, spec=spec: observe(spec, view), lambda view, spec=spec: outcome(spec, view),
                     _flip_state if spec.reward == "flip" else None)
    for t, spec in LOCOMOTION_SPECS.items()
}
