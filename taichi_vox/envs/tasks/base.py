"""What a task is, as data: where its world puts the robot and objects and how long an episode
runs (`TaskWorld`), its observation layout (`ObsPart`), its reward and termination rule table
(`RewardRule`), which the kernel compiles (`kernels.observations`, `kernels.rewards`), its
random per-environment starts, and a table describing it (Brax style).

Every task's facts are written in its family module (`locomotion`, `manipulation`, `shape`),
one place per task; `registry` collects them into the one list of task ids, and
`envs.task_worlds` builds a task's world from its `TaskWorld`. The NumPy definitions the kernel
is checked against live in the tests (tests/reference/tasks).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ..constants import ROBOT_NAME


@dataclass(frozen=True)
class PlacedObject:
    """An object a task loads from a one-object world file, renames and places at cell (x, y)."""

    world_file: str
    name: str
    x: int
    y: int


@dataclass(frozen=True)
class TaskWorld:
    """The world of one task: file, robot cell, objects added in code, episode limit.

    ``objects_at(offsets)``: the code-added objects for a drawn offset (Catcher-v0's package and
    pegs), which then replace ``extra_objects`` (those at the default offset)."""

    task_id: str
    world_file: str
    robot_origin: tuple[int, int]  # world cell of the body's bottom-left cell
    max_episode_steps: int
    extra_objects: tuple[PlacedObject, ...] = ()  # added after the robot, in this order
    objects_at: Callable[[tuple[int, int]], tuple[PlacedObject, ...]] | None = None
    # a world given as data instead of a packaged file (a task made by `register_task`): a
    # `world_file.WorldSpec`, copied for every build; not compared (a task is its id and rules)
    world_spec: object | None = field(default=None, compare=False)


@dataclass(frozen=True)
class ObsPart:
    """One part of a task's observation, in the task's order (the kernel writes them:
    `kernels.observations`).

    kind: "vel" (an object's COM velocity, 2), "ort" (its orientation estimate, 1), "delta" (its
    COM minus the robot's, 2), "rel" (the robot's points minus its COM, 2n), "floor" / "ceil"
    (distances to the `terrain` objects below / above the robot's COM in 2 sight_dist + 1 voxel
    columns), "goal_index" (1) and "goal_x" (goal x, goal x - robot COM x) of
    BidirectionalWalker-v0.
    """

    kind: str
    object: str = ROBOT_NAME
    terrain: tuple[str, ...] = ()
    sight_dist: int = 0

    def size(self, robot_points: int) -> int:
        fixed = {"vel": 2, "ort": 1, "delta": 2, "goal_index": 1, "goal_x": 2}
        if self.kind == "rel":
            return 2 * int(robot_points)
        if self.kind in ("floor", "ceil"):
            return 2 * self.sight_dist + 1
        return fixed[self.kind]


@dataclass(frozen=True)
class RewardTerm:
    """One term of a weighted reward sum (`RewardRule.terms`): a catalogue kind (a
    `kernels.layout.REWARD` name, `func` None) or a Taichi function of the step's read-back
    (`func`, named `name`; `kernels.rewards` says what it receives), times `weight`."""

    name: str
    weight: float
    func: Callable | None = None


@dataclass(frozen=True)
class RewardRule:
    """A task's reward and termination as the kernel computes them (`kernels.rewards`): the
    reward kind (a `kernels.layout.REWARD` name), the world object it reads besides the robot,
    and its thresholds by name (`kernels.layout.TASK_PARAMS` without the ``task_`` prefix:
    goal_x, goal_y, goal_bonus, object_goal_x, fall_y, flip_lo, flip_hi, min_x, target_x,
    target_y, low_y, low_y_far, switch_x); a rule that is not given never fires. Kind
    "weighted" (a task of `register_task`) sums `terms` instead, in their order."""

    kind: str
    task_object: str | None = None
    values: Mapping[str, float] = field(default_factory=dict)
    terms: tuple[RewardTerm, ...] = ()


@dataclass(frozen=True)
class Task:
    """One EvoGym task: its id, the observation the kernel writes and the reward and termination
    rule it computes; ``init_state(rng, n) -> dict``: the task's random per-environment state of
    new episodes (Catcher-v0's offsets, BidirectionalWalker-v0's goals; ``None`` when
    deterministic), drawn on the host at resets; ``world``: its placement and episode limit
    (``None``, for a task declared by hand: the registered task of the same id places it)."""

    task_id: str
    observation: tuple[ObsPart, ...]
    rule: RewardRule
    init_state: Callable[[np.random.Generator, int], dict] | None = None
    description: str = ""  # a short table of observation, reward and termination (Brax style)
    world: TaskWorld | None = None

    def observation_size(self, robot_points: int, n_actuators: int = 0) -> int:  # noqa: ARG002
        """The length EvoGym declares for a robot of `robot_points` points."""
        return sum(part.size(robot_points) for part in self.observation)
