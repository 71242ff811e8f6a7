"""EvoGym 2.0.0's locomotion, climbing, jumping, flipping and balancing tasks, as data.

Eighteen tasks, defined in EvoGym's ``evogym/envs/`` as:

=====================  ==============  ==================
task id                EvoGym class    file
=====================  ==============  ==================
Walker-v0              WalkingFlat     walk.py
BridgeWalker-v0        SoftBridge      walk.py
CaveCrawler-v0         Duck            walk.py
UpStepper-v0           StepsUp         traverse.py
DownStepper-v0         StepsDown       traverse.py
ObstacleTraverser-v0   WalkingBumpy    traverse.py
ObstacleTraverser-v1   WalkingBumpy2   traverse.py
Hurdler-v0             VerticalBarrier traverse.py
PlatformJumper-v0      FloatingPlatform traverse.py
GapJumper-v0           Gaps            traverse.py
Traverser-v0           BlockSoup       traverse.py
Climber-v0/v1/v2       Climb0/1/2      climb.py
Jumper-v0              StationaryJump  jump.py
Flipper-v0             Flipping        flip.py
Balancer-v0            Balance         balance.py
Balancer-v1            BalanceJump     balance.py
=====================  ==============  ==================

Conventions (all tasks): units are simulation units (0.1 per voxel); ``com`` is the mean of
the robot's points, ``c0`` at the step's start (``view.before``) and ``c1`` at its end
(``view.after``); ``ort`` is EvoGym's orientation estimate of the robot at the step's end
(`sensing.orientation`, relative to the reset state); ``rel`` is the robot's points minus
its COM, all x offsets then all y offsets (2 n entries for n points). On a step where the
simulator is unstable EvoGym keeps the previous state (c1 == c0), subtracts 3 from the reward
and terminates; the other rules below then still apply, in EvoGym's order. Thresholds are
written as EvoGym writes them (e.g. ``99 * 0.1``, a float slightly above 9.9).

Each row below holds all of one task's facts: where its world puts the robot (the cell given
to ``add_from_array``), its gymnasium episode limit (``max_episode_steps``), the world file
(the task id's own unless named) and any objects it adds in code (Traverser-v0's blocks), then
its observation parts and the reward and termination rules the kernel compiles (`reward_rule`).
Each task's ``description`` holds its table (observation layout, reward, termination). A new
locomotion task with one of these rewards is one `LocomotionSpec` row below and its world's
JSON file (``envs/world_files``); `registry` picks it up. Flipper-v0 counts its full turns in
the kernel. Placements and limits are read from EvoGym 2.0.0's ``evogym/__init__.py`` and
``evogym/envs/*.py``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

from ..constants import GOAL_BONUS, TRAVERSE_GOAL_BONUS, VOXEL_SIZE
from .base import ObsPart, PlacedObject, RewardRule, Task, TaskWorld


# the flip rules: orientation strictly inside (lo, hi) terminates with -3
FLIP_WIDE = (math.pi / 2 - math.pi / 12, 3 * math.pi / 2 + math.pi / 12)  # UpStepper-v0
FLIP = (math.pi / 2, 3 * math.pi / 2)  # DownStepper-v0, ObstacleTraverser-v0, Hurdler-v0, PlatformJumper-v0


@dataclass(frozen=True)
class Sensor:
    """A floor or ceiling sensing part of the observation (`sensing.floor_distances`)."""

    kind: str  # "floor" | "ceil"
    terrain: tuple[str, ...]  # EvoGym's terrain_list, in its order
    sight_dist: int

    @property
    def size(self) -> int:
        return 2 * self.sight_dist + 1


@dataclass(frozen=True)
class LocomotionSpec:
    """One task's definition as data: observation parts, reward, termination rules."""

    task_id: str
    evogym_class: str
    robot_origin: tuple[int, int]  # world cell of the body's bottom-left cell
    max_episode_steps: int
    parts: tuple  # of "vel", "ort", "rel" and Sensor, in EvoGym's order
    reward: str  # "dx" | "dy" | "climb2" | "jump" | "flip" | "balance"
    goal_x: float | None = None  # c1.x > goal_x: terminate, reward += goal_bonus
    goal_y: float | None = None  # c1.y > goal_y: terminate, reward += goal_bonus
    goal_bonus: float = 0.0
    fall_y: float | None = None  # c1.y < fall_y: reward -= 3, terminate (before the flip rule)
    flip: tuple[float, float] | None = None  # lo < ort < hi: terminate, reward -= 3
    min_x: float | None = None  # c1.x < min_x: terminate (Flipper-v0, no penalty)
    balance_target: tuple[float, float] | None = None  # (x, y) of Balancer's reward
    world_file: str | None = None  # the packaged world file; None: the one named as the task
    extra_objects: tuple[PlacedObject, ...] = ()  # objects added after the robot, in this order

    @property
    def world(self) -> TaskWorld:
        """The task's placement and episode limit."""
        return TaskWorld(self.task_id, self.world_file or self.task_id, tuple(self.robot_origin),
                         int(self.max_episode_steps), tuple(self.extra_objects))

    def observation_size(self, robot_points: int, n_actuators: int = 0) -> int:
        size = 0
        for part in self.parts:
            size += 2 * int(robot_points) if part == "rel" else 1 if part == "ort" else 2 if part == "vel" \
                else part.size
        return size


def _v(k: float) -> float:
    return k * VOXEL_SIZE  # EvoGym's `k*self.VOXEL_SIZE`


def _block_soup() -> tuple[PlacedObject, ...]:
    """Traverser-v0's 27 rigid blocks `block_{i}`: (x, y, side) from EvoGym's BlockSoup."""
    blocks = [
        (20, 1, 3), (24, 1, 3), (27, 1, 2), (31, 1, 3), (34, 1, 3), (38, 1, 2), (41, 1, 3), (45, 1, 3),
        (21, 4, 3), (24, 4, 2), (26, 4, 1), (29, 4, 2), (31, 4, 3), (34, 4, 2), (36, 4, 2), (40, 4, 3),
        (43, 4, 2), (46, 4, 3),
    ]
    blocks += [(x, 7, 2) for x in range(20, 45, 3)]  # a top row of nine 2x2 blocks
    return tuple(PlacedObject(f"rigid_{s}x{s}", f"block_{i}", x, y) for i, (x, y, s) in enumerate(blocks))


_G = ("ground",)
SPECS = (  # task id, EvoGym class, robot cell, episode limit, observation parts, reward, rules
    LocomotionSpec("Walker-v0", "WalkingFlat", (1, 1), 500, ("vel", "rel"), "dx", goal_x=_v(99), goal_bonus=GOAL_BONUS),
    LocomotionSpec("BridgeWalker-v0", "SoftBridge", (2, 5), 500, ("vel", "ort", "rel"), "dx",
                   goal_x=_v(60), goal_bonus=GOAL_BONUS),
    LocomotionSpec("UpStepper-v0", "StepsUp", (1, 1), 600, ("vel", "ort", "rel", Sensor("floor", _G, 5)), "dx",
                   goal_x=_v(69), goal_bonus=TRAVERSE_GOAL_BONUS, flip=FLIP_WIDE),
    LocomotionSpec("DownStepper-v0", "StepsDown", (1, 11), 500, ("vel", "ort", "rel", Sensor("floor", _G, 5)), "dx",
                   goal_x=_v(74), goal_bonus=TRAVERSE_GOAL_BONUS, flip=FLIP),
    LocomotionSpec("ObstacleTraverser-v0", "WalkingBumpy", (2, 1), 1000,
                   ("vel", "ort", "rel", Sensor("floor", _G, 5)), "dx", goal_x=_v(79), goal_bonus=TRAVERSE_GOAL_BONUS, flip=FLIP),
    LocomotionSpec("ObstacleTraverser-v1", "WalkingBumpy2", (2, 4), 1000,
                   ("vel", "ort", "rel", Sensor("floor", _G, 5)), "dx", goal_x=_v(59), goal_bonus=TRAVERSE_GOAL_BONUS),
    LocomotionSpec("Hurdler-v0", "VerticalBarrier", (2, 4), 1000, ("vel", "ort", "rel", Sensor("floor", _G, 5)), "dx",
                   flip=FLIP),
    LocomotionSpec("PlatformJumper-v0", "FloatingPlatform", (1, 6), 1000,
                   ("vel", "ort", "rel", Sensor("floor", tuple(f"platform_{i}" for i in range(1, 8)), 5)), "dx",
                   fall_y=0.4, flip=FLIP),
    LocomotionSpec("GapJumper-v0", "Gaps", (1, 6), 1000,
                   ("vel", "ort", "rel", Sensor("floor", tuple(f"platform_{i}" for i in range(1, 6)), 5)), "dx",
                   fall_y=_v(4)),
    LocomotionSpec("Traverser-v0", "BlockSoup", (1, 9), 600,
                   ("vel", "ort", "rel", Sensor("floor", ("ground",) + tuple(f"block_{i}" for i in range(27)), 5)),
                   "dx", goal_x=_v(59), goal_bonus=TRAVERSE_GOAL_BONUS, extra_objects=_block_soup()),
    LocomotionSpec("CaveCrawler-v0", "Duck", (1, 2), 1000,
                   ("vel", "rel", Sensor("floor", ("terrain",), 5), Sensor("ceil", ("terrain",), 5)), "dx",
                   goal_x=_v(69), goal_bonus=GOAL_BONUS),
    LocomotionSpec("Climber-v0", "Climb0", (1, 1), 400, ("vel", "rel"), "dy", goal_y=_v(86), goal_bonus=GOAL_BONUS),
    LocomotionSpec("Climber-v1", "Climb1", (1, 1), 600, ("vel", "rel"), "dy", goal_y=_v(65), goal_bonus=GOAL_BONUS),
    LocomotionSpec("Climber-v2", "Climb2", (1, 1), 1000, ("vel", "ort", "rel", Sensor("ceil", ("pipe",), 3)),
                   "climb2"),
    LocomotionSpec("Jumper-v0", "StationaryJump", (32, 1), 500, ("vel", "rel", Sensor("floor", _G, 2)), "jump"),
    LocomotionSpec("Flipper-v0", "Flipping", (60, 1), 600, ("ort", "rel"), "flip", min_x=_v(1)),
    LocomotionSpec("Balancer-v0", "Balance", (15, 3), 600, ("ort", "rel"), "balance",
                   balance_target=(_v(17), _v(5.0))),
    LocomotionSpec("Balancer-v1", "BalanceJump", (10, 1), 600, ("ort", "rel"), "balance",
                   balance_target=(_v(17.5), _v(6))),
)


# ----------------------------------------------------------------------------- descriptions
_REWARD_TEXT = {
    "dx": "c1.x - c0.x",
    "dy": "c1.y - c0.y",
    "climb2": "(c1.y - c0.y) + 0.2 (c1.x - c0.x)",
    "jump": "10 (c1.y - c0.y) - 5 |c1.x - c0.x|",
    "flip": "unrolled orientation gained: (k1 2pi + ort1) - (k0 2pi + ort0), k counting full turns "
            "(k -= 1 when ort goes from < pi/3 to > 5pi/3, += 1 the other way)",
}


def _describe(spec: LocomotionSpec) -> str:
    rows, start = [], 0
    for part in spec.parts:
        if part == "vel":
            rows.append((f"{start}:{start + 2}", "robot COM velocity (x, y)"))
            start += 2
        elif part == "ort":
            rows.append((f"{start}", "robot orientation estimate (rad, [0, 2 x 3.1415926))"))
            start += 1
        elif part == "rel":
            rows.append((f"{start}:{start}+2n", "robot points minus COM: n x offsets, then n y offsets"))
            start = f"{start}+2n"
        else:
            what = "below (floor)" if part.kind == "floor" else "above (ceiling)"
            rows.append((f"{start}:+{part.size}", f"distance {what} to {', '.join(part.terrain[:3])}"
                         f"{', ...' if len(part.terrain) > 3 else ''} in {part.size} voxel columns "
                         f"(sight_dist {part.sight_dist}), clipped to 0.5"))
            start = f"{start}+{part.size}"
    if spec.reward == "balance":
        tx, ty = spec.balance_target
        reward = f"(|{tx:g} - c0.x| - |{tx:g} - c1.x|) + (|{ty:g} - c0.y| - |{ty:g} - c1.y|)"
    else:
        reward = _REWARD_TEXT[spec.reward]
    term = ["unstable simulation: reward -3"]
    if spec.goal_x is not None:
        term.append(f"c1.x > {spec.goal_x!r}: reward +{spec.goal_bonus:g}")
    if spec.goal_y is not None:
        term.append(f"c1.y > {spec.goal_y!r}: reward +{spec.goal_bonus:g}")
    if spec.fall_y is not None:
        term.append(f"c1.y < {spec.fall_y!r}: reward -3")
    if spec.flip is not None:
        term.append(f"{spec.flip[0]:.6f} < ort < {spec.flip[1]:.6f}: reward -3")
    if spec.min_x is not None:
        term.append(f"c1.x < {spec.min_x!r} (no penalty)")
    lines = [f"{spec.task_id} (EvoGym {spec.evogym_class}); observation size "
             f"{spec.observation_size(0) if 'rel' not in spec.parts else str(spec.observation_size(0)) + ' + 2n'}",
             "", "| observation | entries |", "|---|---|"]
    lines += [f"| {what} | {where} |" for where, what in rows]
    lines += ["", f"reward: {reward}", "terminated when any of: " + "; ".join(term) + " (rules add up)"]
    return "\n".join(lines)


def reward_rule(spec: LocomotionSpec) -> RewardRule:
    """The kernel's rule table of `spec`: its reward kind and the thresholds it gives."""
    values = {}
    if spec.goal_x is not None:
        values.update(goal_x=spec.goal_x, goal_bonus=spec.goal_bonus)
    if spec.goal_y is not None:
        values.update(goal_y=spec.goal_y, goal_bonus=spec.goal_bonus)
    if spec.fall_y is not None:
        values["fall_y"] = spec.fall_y
    if spec.flip is not None:
        values.update(flip_lo=spec.flip[0], flip_hi=spec.flip[1])
    if spec.min_x is not None:
        values["min_x"] = spec.min_x
    if spec.balance_target is not None:
        values.update(target_x=spec.balance_target[0], target_y=spec.balance_target[1])
    return RewardRule(spec.reward, None, values)


def observation_parts(spec: LocomotionSpec) -> tuple[ObsPart, ...]:
    """`spec`'s observation as the kernel's parts."""
    parts = []
    for part in spec.parts:
        if isinstance(part, Sensor):
            parts.append(ObsPart(part.kind, terrain=part.terrain, sight_dist=part.sight_dist))
        else:
            parts.append(ObsPart(part))
    return tuple(parts)


def locomotion_task(spec: LocomotionSpec) -> Task:
    """`spec` as a `Task`: placement and limit, observation parts, rule table, description."""
    return Task(task_id=spec.task_id, observation=observation_parts(spec), rule=reward_rule(spec),
                description=_describe(spec), world=spec.world)


LOCOMOTION_SPECS: MappingProxyType = MappingProxyType({s.task_id: s for s in SPECS})
LOCOMOTION_TASKS: dict[str, Task] = {s.task_id: locomotion_task(s) for s in SPECS}

__all__ = ["LOCOMOTION_SPECS", "LOCOMOTION_TASKS", "LocomotionSpec", "Sensor", "locomotion_task", "observation_parts",
           "reward_rule"]
