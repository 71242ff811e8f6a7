"""The one registry of tasks: gymnasium ids, the CLI's choices, analysis labels, the task worlds
(`envs.task_worlds`) and the paper's two worlds (`envs.worlds`) read it.

Each family module (`locomotion`, `manipulation`, `shape`) defines its tasks in one table,
id -> `Task` (placement and limit, observation, rule table); `collect` merges the tables into
`TASKS` and `TASK_IDS`, in EvoGym's order (``BASELINE_ENV_NAMES``), a task EvoGym does not list
following in its family's order. So a new task is a row of its family's table, and nothing here.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping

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

def random_start_task_ids() -> tuple[str, ...]:
    """Tasks whose start is drawn anew for every episode (`Task.init_state`): the batched
    `evaluate` scores fixed episodes, so these are not scored in the kernel (`kernels.rewards.NOT_FUSED`
    is this set) and runs cannot use them; gymnasium and PPO can."""
    return tuple(t for t, task in TASKS.items() if task.init_state is not None)


RANDOM_START_REASON = ("its start is drawn anew at random for every episode, and runs score fixed episodes "
                       "(tvox ppo and the gymnasium environment take it)")


def kernel_scored_task_ids() -> tuple[str, ...]:
    """The task ids `evaluate` scores in the kernel, which `tvox evolve`/`grid`/`retrain` accept."""
    refused = set(random_start_task_ids())
    return tuple(t for t in TASK_IDS if t not in refused)


# the paper's two worlds: short name -> the task whose world (and goal line, its rule's goal_x)
# it is; `envs.worlds.get_world` builds them
PAPER_WORLDS: Mapping[str, str] = {"walker": "Walker-v0", "bridge": "BridgeWalker-v0"}


def unknown_task(task_id) -> ValueError:
    """The one error for a task id that is not registered (it lists the valid ids)."""
    return ValueError(UNKNOWN_TASK.format(task_id=task_id, valid=", ".join(TASK_IDS)))


def get_task(task_id: str) -> Task:
    """A registered task by id; ValueError listing the valid ids."""
    if task_id not in TASKS:
        raise unknown_task(task_id)
    return TASKS[task_id]
