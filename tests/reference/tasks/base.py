"""What the NumPy reference of a task reads and returns: every object's points after an env
step (`StepView`, batched over N environments, simulation units: 0.1 per voxel) in, observations,
rewards and termination flags for all N environments out, without per-environment loops.
EvoGym 2.0.0's task classes (``evogym/envs/*.py``) are the reference for every definition; the
kernel computes the same (`taichi_vox.kernels.observations`, `taichi_vox.kernels.rewards`) and
is checked against this, step by step (tests/gym/test_kernel_tasks.py).

Snapshot semantics follow EvoGym: ``before`` is the state at the start of the env step,
``after`` at its end; on a step where the simulator reports instability EvoGym keeps its last
snapshot, so ``after`` equals ``before`` for that environment.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

@dataclass(frozen=True)
class Snapshot:
    """Point positions and velocities (the RK4 state) of every object at one time.

    ``pos[name]`` / ``vel[name]`` are (N, n_points, 2); the robot ('robot') is padded to the
    batch's largest body with NaN past ``robot_points[i]`` points.
    """

    pos: Mapping[str, np.ndarray]
    vel: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class StepView:
    """Everything a task may read after one env step of N environments."""

    before: Snapshot  # at the start of the step (after a reset: the reset state)
    after: Snapshot  # at its end (== before where the step was unstable)
    initial: Snapshot  # at reset (EvoGym's snapshot 0, e.g. for orientation)
    robot_points: np.ndarray  # (N,) valid robot points per environment
    time: np.ndarray  # (N,) env steps since reset, counting this one (EvoGym's get_time())
    unstable: np.ndarray  # (N,) bool: the simulator's instability flag for this step
    state: dict = field(default_factory=dict)  # the task's own per-environment arrays (e.g. goals)


@dataclass(frozen=True)
class Observation:
    """A batch of observation vectors, padded to one length, with the mask of valid entries."""

    values: np.ndarray  # (N, D) float64, 0 where not valid
    valid: np.ndarray  # (N, D) bool


@dataclass(frozen=True)
class ReferenceTask:
    """One task's NumPy definition: ``observe(view) -> Observation`` (after reset: a view whose
    before/after/initial are the reset state and time 0); ``outcome(view) -> (reward (N,),
    terminated (N,) bool)``, EvoGym's step reward and termination, instability included; and
    the declared task's ``init_state`` (its random per-environment starts)."""

    task_id: str
    observe: Callable[[StepView], Observation]
    outcome: Callable[[StepView], tuple[np.ndarray, np.ndarray]]
    init_state: Callable[[np.random.Generator, int], dict] | None = None

    def observation_size(self, robot_points: int, n_actuators: int = 0) -> int:
        """The declared task's observation length (the kernel writes that many entries)."""
        from taichi_vox.envs.tasks.registry import get_task

        return get_task(self.task_id).observation_size(robot_points, n_actuators)
