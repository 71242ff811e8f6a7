"""The one registry of tasks: gymnasium ids, the CLI's choices, analysis labels, the task worlds
(`envs.task_worlds`) and the paper's two worlds (`envs.worlds`) read it.

Each family module (`locomotion`, `manipulation`, `shape`) defines its tasks in one table,
id -> `Task` (placement and limit, observation, rule table); `collect` merges the tables into
`TASKS` and `TASK_IDS`, in EvoGym's order (``BASELINE_ENV_NAMES``), a task EvoGym does not list
following in its family's order. So a new task is a row of its family's table, and nothing here.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from ..constants import UNKNOWN_TASK
from .base import Task
from .locomotion import LOCOMOTION_TASKS
from .manipulation import MANIPULATION_TASKS
from .shape import SHAPE_TASKS

# EvoGym 2.0.0's evogym.BASELINE_ENV_NAMES (evogym/utils.py): the order tasks are listed in
EVOGYM_ORDER = (
    "Walker-v0", "BridgeWalker-v0", "BidirectionalWalker-v0", "Carrier-v0", "Carrier-v1", "Pusher-v0",
    "Pusher-v1", "Thrower-v0", "Catcher-v0", "BeamToppler-v0", "BeamSlider-v0", "Lifter-v0", "Climber-v0",
    "Climber-v1", "Climber-v2", "UpStepper-v0", "DownStepper-v0", "ObstacleTraverser-v0",
    "ObstacleTraverser-v1", "Hurdler-v0", "PlatformJumper-v0", "GapJumper-v0", "Traverser-v0",
    "CaveCrawler-v0", "AreaMaximizer-v0", "AreaMinimizer-v0", "WingspanMazimizer-v0", "HeightMaximizer-v0",
    "Flipper-v0", "Jumper-v0", "Balancer-v0", "Balancer-v1",
)

FAMILIES: Mapping[str, Mapping[str, Task]] = {
    "locomotion": LOCOMOTION_TASKS, "manipulation": MANIPULATION_TASKS, "shape": SHAPE_TASKS,
}


def collect(tables: Iterable[Mapping[str, Task]]) -> dict[str, Task]:
    """Merge family tables (id -> Task) into one, in EvoGym's order, then the tasks EvoGym does
    not list in the tables' order; RuntimeError for an id defined twice, a table keyed by another
    id than its task's, or a task without a placement. Pure: builds a new dict every call."""
    tasks: dict[str, Task] = {}
    for table in tables:
        for task_id, task in table.items():
            if task.task_id != task_id:
                raise RuntimeError(f"task table key {task_id!r} holds task {task.task_id!r}")
            if task_id in tasks:
                raise RuntimeError(f"task {task_id!r} is defined twice")
            if task.world is None:
                raise RuntimeError(f"task {task_id!r} has no placement (Task.world)")
            tasks[task_id] = task
    order = [t for t in EVOGYM_ORDER if t in tasks] + [t for t in tasks if t not in EVOGYM_ORDER]
    return {t: tasks[t] for t in order}


TASKS: dict[str, Task] = collect(FAMILIES.values())
TASK_IDS: tuple[str, ...] = tuple(TASKS)

# tasks defined at run time (`taichi_vox.register_task`; the CLI's --env-module imports a file
# that calls it), id -> Task in registration order; looked up by id as the built-in ones
CUSTOM_TASKS: dict[str, Task] = {}


# where a registered task came from: id -> the module the CLI's --env-module imported (an absolute
# file path or a dotted module name), which a run's config.json records to find it again
CUSTOM_TASK_SOURCES: dict[str, str] = {}


def add_custom_task(task: Task) -> None:
    """Make a registered task known by its id (`register_task` calls it once all checks passed)."""
    if task.task_id in TASKS or task.task_id in CUSTOM_TASKS:
        raise ValueError(f"task {task.task_id!r} is already defined")
    CUSTOM_TASKS[task.task_id] = task


def is_custom_task(task_id) -> bool:
    """True for a task registered at run time (not one of the built-in tasks)."""
    return isinstance(task_id, str) and task_id in CUSTOM_TASKS


def task_definition(task: Task) -> dict:
    """A registered task as JSON-able data (what a run's config.json records, and what a resumed
    run must match): its world, robot cell, limit, observation, reward terms and thresholds; a
    Taichi term by its name and the SHA-256 of its source."""
    import hashlib
    import inspect

    def term(t):
        if t.func is None:
            return {"term": t.name, "weight": t.weight}
        try:
            source = inspect.getsource(t.func)
        except (OSError, TypeError):
            source = ""
        return {"term": t.name, "weight": t.weight, "taichi_source_sha256": hashlib.sha256(source.encode()).hexdigest()}

    world = task.world
    spec = world.world_spec
    digest = hashlib.sha256()
    for o in [] if spec is None else spec.objects:  # the world's cells, materials and connections
        digest.update(repr((o.name, tuple(int(v) for v in o.origin), np.asarray(o.grid).astype(int).tolist(),
                            None if o.connections is None else np.asarray(o.connections).astype(int).tolist()))
                      .encode())
    rule = task.rule
    return {
        "task_id": task.task_id,
        "world": {"file": world.world_file, "grid_size": None if spec is None else [int(v) for v in spec.grid_size],
                  "objects": [] if spec is None else [o.name for o in spec.objects],
                  "sha256": digest.hexdigest()},
        "robot_origin": [int(v) for v in world.robot_origin], "max_episode_steps": int(world.max_episode_steps),
        "observation": [{"kind": p.kind, "object": p.object, "terrain": list(p.terrain), "sight_dist": p.sight_dist}
                        for p in task.observation],
        "reward": [term(t) for t in rule.terms] if rule.terms else [{"term": rule.kind, "weight": 1.0}],
        "task_object": rule.task_object, "terminations": {k: float(v) for k, v in sorted(rule.values.items())},
    }


def custom_task_ids() -> tuple[str, ...]:
    """The ids registered at run time (`register_task`), in registration order."""
    return tuple(CUSTOM_TASKS)


def task_ids() -> tuple[str, ...]:
    """Every task id known now: the built-in ones (`TASK_IDS`), then those registered at run time."""
    return (*TASK_IDS, *CUSTOM_TASKS)


def has_task(task_id) -> bool:
    """True for a built-in or a registered task id."""
    return isinstance(task_id, str) and (task_id in TASKS or task_id in CUSTOM_TASKS)

def random_start_task_ids() -> tuple[str, ...]:
    """Tasks whose start is drawn anew for every episode (`Task.init_state`): the batched
    `evaluate` scores fixed episodes, so these are not scored in the kernel (`kernels.rewards.NOT_FUSED`
    is this set) and runs cannot use them; gymnasium and PPO can."""
    return tuple(t for t, task in TASKS.items() if task.init_state is not None)


RANDOM_START_REASON = ("its start is drawn anew at random for every episode, and runs score fixed episodes "
                       "(tvox ppo and the gymnasium environment take it)")


def kernel_scored_task_ids() -> tuple[str, ...]:
    """The built-in task ids `evaluate` scores in the kernel, which `tvox evolve`/`grid`/`retrain`
    accept (and every registered one: `custom_task_ids`)."""
    refused = set(random_start_task_ids())
    return tuple(t for t in TASK_IDS if t not in refused)


# the paper's two worlds: short name -> the task whose world (and goal line, its rule's goal_x)
# it is; `envs.worlds.get_world` builds them
PAPER_WORLDS: Mapping[str, str] = {"walker": "Walker-v0", "bridge": "BridgeWalker-v0"}


def unknown_task(task_id) -> ValueError:
    """The one error for a task id that is not registered (it lists the valid ids)."""
    return ValueError(UNKNOWN_TASK.format(task_id=task_id, valid=", ".join(task_ids())))


def get_task(task_id: str) -> Task:
    """A built-in or registered task by id; ValueError listing the valid ids."""
    if not has_task(task_id):
        raise unknown_task(task_id)
    return TASKS[task_id] if task_id in TASKS else CUSTOM_TASKS[task_id]
