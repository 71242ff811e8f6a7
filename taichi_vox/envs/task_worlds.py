"""Where each of EvoGym 2.0.0's 32 baseline tasks puts its robot and objects (spec section 7).

Per task: the world file, the cell given to `add_from_array` for the robot, the objects the
task adds in code (Traverser-v0's blocks, Catcher-v0's package and pegs) and the gymnasium
episode limit (`max_episode_steps`). Facts read from EvoGym 2.0.0's `evogym/__init__.py`,
`evogym/utils.py` (BASELINE_ENV_NAMES) and `evogym/envs/*.py`.
"""
from __future__ import annotations

import random
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from .constants import ROBOT_NAME
from .world_file import WorldObjectSpec, WorldSpec, packaged_world


@dataclass(frozen=True)
class PlacedObject:
    """An object a task loads from a one-object world file, renames and places at cell (x, y)."""

    world_file: str
    name: str
    x: int
    y: int


@dataclass(frozen=True)
class TaskWorld:
    """The world of one task: file, robot cell, objects added in code, episode limit."""

    task_id: str
    world_file: str
    robot_origin: tuple[int, int]  # world cell of the body's bottom-left cell
    max_episode_steps: int
    extra_objects: tuple[PlacedObject, ...] = ()  # added after the robot, in this order


def _block_soup() -> tuple[PlacedObject, ...]:
    """Traverser-v0's 27 rigid blocks `block_{i}`: (x, y, side) from EvoGym's BlockSoup."""
    blocks = [
        (20, 1, 3), (24, 1, 3), (27, 1, 2), (31, 1, 3), (34, 1, 3), (38, 1, 2), (41, 1, 3), (45, 1, 3),
        (21, 4, 3), (24, 4, 2), (26, 4, 1), (29, 4, 2), (31, 4, 3), (34, 4, 2), (36, 4, 2), (40, 4, 3),
        (43, 4, 2), (46, 4, 3),
    ]
    blocks += [(x, 7, 2) for x in range(20, 45, 3)]  # a top row of nine 2x2 blocks
    return tuple(PlacedObject(f"rigid_{s}x{s}", f"block_{i}", x, y) for i, (x, y, s) in enumerate(blocks))


_TASKS = (
    TaskWorld("Walker-v0", "Walker-v0", (1, 1), 500),
    TaskWorld("BridgeWalker-v0", "BridgeWalker-v0", (2, 5), 500),
    TaskWorld("BidirectionalWalker-v0", "BidirectionalWalker-v0", (33, 1), 1000),
    TaskWorld("Carrier-v0", "Carrier-v0", (1, 1), 500),
    TaskWorld("Carrier-v1", "Carrier-v1", (1, 4), 1000),
    TaskWorld("Pusher-v0", "Pusher-v0", (1, 1), 500),
    TaskWorld("Pusher-v1", "Pusher-v1", (13, 1), 600),
    TaskWorld("Thrower-v0", "Thrower-v0", (1, 1), 300),
    TaskWorld("Catcher-v0", "Walker-v0", (22, 1), 400),  # package and pegs: see catcher_objects
    TaskWorld("BeamToppler-v0", "BeamToppler-v0", (1, 1), 1000),
    TaskWorld("BeamSlider-v0", "BeamSlider-v0", (1, 1), 1000),
    TaskWorld("Lifter-v0", "Lifter-v0", (2, 3), 300),
    TaskWorld("Climber-v0", "Climber-v0", (1, 1), 400),
    TaskWorld("Climber-v1", "Climber-v1", (1, 1), 600),
    TaskWorld("Climber-v2", "Climber-v2", (1, 1), 1000),
    TaskWorld("UpStepper-v0", "UpStepper-v0", (1, 1), 600),
    TaskWorld("DownStepper-v0", "DownStepper-v0", (1, 11), 500),
    TaskWorld("ObstacleTraverser-v0", "ObstacleTraverser-v0", (2, 1), 1000),
    TaskWorld("ObstacleTraverser-v1", "ObstacleTraverser-v1", (2, 4), 1000),
    TaskWorld("Hurdler-v0", "Hurdler-v0", (2, 4), 1000),
    TaskWorld("PlatformJumper-v0", "PlatformJumper-v0", (1, 6), 1000),
    TaskWorld("GapJumper-v0", "GapJumper-v0", (1, 6), 1000),
    TaskWorld("Traverser-v0", "Traverser-v0", (1, 9), 600, _block_soup()),
    TaskWorld("CaveCrawler-v0", "CaveCrawler-v0", (1, 2), 1000),
    TaskWorld("AreaMaximizer-v0", "ShapeChange", (7, 1), 600),
    TaskWorld("AreaMinimizer-v0", "ShapeChange", (7, 1), 600),
    TaskWorld("WingspanMazimizer-v0", "ShapeChange", (7, 1), 600),  # EvoGym's spelling
    TaskWorld("HeightMaximizer-v0", "ShapeChange", (7, 1), 500),
    TaskWorld("Flipper-v0", "Flipper-v0", (60, 1), 600),
    TaskWorld("Jumper-v0", "Jumper-v0", (32, 1), 500),
    TaskWorld("Balancer-v0", "Balancer-v0", (15, 3), 600),
    TaskWorld("Balancer-v1", "Balancer-v1", (10, 1), 600),
)

TASK_IDS = tuple(task.task_id for task in _TASKS)  # EvoGym's BASELINE_ENV_NAMES order
TASK_WORLDS = MappingProxyType({task.task_id: task for task in _TASKS})

# Catcher-v0 draws the package's offset with random.randint(-6, 4) and random.randint(0, 5)
# (both ends included) every time the env is built or reset.
CATCHER_DX_RANGE = (-6, 4)
CATCHER_DY_RANGE = (0, 5)
CATCHER_DEFAULT_OFFSETS = (0, 0)  # no offset: the cells EvoGym's code names before adding one


def task_info(task_id: str) -> TaskWorld:
    """The placement record of one task; ValueError listing the valid ids for an unknown one."""
    if task_id not in TASK_WORLDS:
        raise ValueError(f"unknown task {task_id!r}; valid ids: {', '.join(TASK_IDS)}")
    return TASK_WORLDS[task_id]


def draw_catcher_offsets(rng: random.Random | np.random.Generator) -> tuple[int, int]:
    """Draw Catcher-v0's (dx, dy) in EvoGym's ranges, both ends included.

    A `random.Random` is called exactly as EvoGym calls the `random` module (randint for dx,
    then for dy), so `random.Random(s)` reproduces EvoGym after `random.seed(s)`.
    """
    (dx_lo, dx_hi), (dy_lo, dy_hi) = CATCHER_DX_RANGE, CATCHER_DY_RANGE
    if isinstance(rng, random.Random):
        dx = rng.randint(dx_lo, dx_hi)
        return dx, rng.randint(dy_lo, dy_hi)
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(dx_lo, dx_hi + 1)), int(rng.integers(dy_lo, dy_hi + 1))
    raise TypeError(f"rng must be a random.Random or numpy Generator, got {type(rng).__name__}")


def catcher_objects(offsets: tuple[int, int] = CATCHER_DEFAULT_OFFSETS) -> tuple[PlacedObject, ...]:
    """Catcher-v0's package (package.json) and two pegs (peg.json), shifted by (dx, dy)."""
    dx, dy = offsets
    (dx_lo, dx_hi), (dy_lo, dy_hi) = CATCHER_DX_RANGE, CATCHER_DY_RANGE
    if not (dx_lo <= dx <= dx_hi and dy_lo <= dy <= dy_hi):
        raise ValueError(f"catcher_offsets {offsets!r} outside EvoGym's ranges dx {dx_lo}..{dx_hi}, dy {dy_lo}..{dy_hi}")
    return (
        PlacedObject("package", "package", 21 + dx, 41 + dy),
        PlacedObject("peg", "peg1", 17 + dx, 39 + dy),
        PlacedObject("peg", "peg2", 19 + dx, 25 + dy),
    )


def placed_spec(obj: PlacedObject) -> WorldObjectSpec:
    """The object `obj` loads, renamed and at its cell."""
    (spec,) = packaged_world(obj.world_file).objects  # each of these files holds one object
    return replace(spec, name=obj.name, origin=(obj.x, obj.y))


def task_world(
    task_id: str,
    *,
    body: np.ndarray | None = None,
    connections: np.ndarray | None = None,
    catcher_offsets: tuple[int, int] = CATCHER_DEFAULT_OFFSETS,
) -> tuple[WorldSpec, tuple[int, int]]:
    """Build a task's world as EvoGym's env constructor does; return it and the robot's cell.

    With `body` (and optional `connections`) the robot is added as "robot" at the task's
    cell, between the file's objects and the code-added ones, as EvoGym adds it; without, the
    world holds everything but the robot, and the caller adds it at the returned cell.
    `catcher_offsets` is Catcher-v0's (dx, dy); `draw_catcher_offsets` draws one.
    """
    task = task_info(task_id)
    world = packaged_world(task.world_file)
    world.name = task_id
    if body is not None:
        world.add_from_array(ROBOT_NAME, body, *task.robot_origin, connections=connections)
    extras = catcher_objects(catcher_offsets) if task_id == "Catcher-v0" else task.extra_objects
    for obj in extras:
        world.add_object(placed_spec(obj))
    return world, task.robot_origin
