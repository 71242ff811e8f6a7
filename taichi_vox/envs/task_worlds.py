"""Builds the world of any of EvoGym 2.0.0's tasks as its env constructor does (spec section 7).

The facts -- per task the world file, the cell given to `add_from_array` for the robot, the
objects the task adds in code (Traverser-v0's blocks, Catcher-v0's package and pegs) and the
gymnasium episode limit (`max_episode_steps`) -- are written beside the task's observation and
rule table in its family module (`envs.tasks.locomotion`, `.manipulation`, `.shape`) as a
`TaskWorld`; the ids come from `envs.tasks.registry`. This module reads them and builds the
`WorldSpec`; the names it re-exports (`TASK_IDS`, the Catcher-v0 helpers, ...) are kept for
their importers.
"""
from __future__ import annotations

from dataclasses import replace
from types import MappingProxyType

import numpy as np

from .constants import ROBOT_NAME
from .placement import check_box_free
from .tasks.base import PlacedObject, Task, TaskWorld
from .tasks.manipulation import (CATCHER_DEFAULT_OFFSETS, CATCHER_DX_RANGE, CATCHER_DY_RANGE, catcher_objects,
                                 draw_catcher_offsets)
from .tasks.registry import CUSTOM_TASKS, TASK_IDS, TASKS, unknown_task
from .world_file import WorldObjectSpec, WorldSpec, packaged_world

TASK_WORLDS = MappingProxyType({task_id: task.world for task_id, task in TASKS.items()})

__all__ = ["CATCHER_DEFAULT_OFFSETS", "CATCHER_DX_RANGE", "CATCHER_DY_RANGE", "PlacedObject", "ROBOT_NAME", "TASK_IDS",
           "TASK_WORLDS", "TaskWorld", "catcher_objects", "draw_catcher_offsets", "placed_spec", "task_info",
           "task_world"]


def task_info(task: str | Task | TaskWorld) -> TaskWorld:
    """The placement record of a task (by id, or a `Task`: its own, else its id's); ValueError
    listing the valid ids for an unknown id."""
    if isinstance(task, TaskWorld):
        return task
    if isinstance(task, Task):
        if task.world is not None:
            return task.world
        task = task.task_id
    if task in TASK_WORLDS:
        return TASK_WORLDS[task]
    if task in CUSTOM_TASKS:
        return CUSTOM_TASKS[task].world
    raise unknown_task(task)


def placed_spec(obj: PlacedObject) -> WorldObjectSpec:
    """The object `obj` loads, renamed and at its cell."""
    (spec,) = packaged_world(obj.world_file).objects  # each of these files holds one object
    return replace(spec, name=obj.name, origin=(obj.x, obj.y))


def task_world(
    task_id: str | Task | TaskWorld,
    *,
    body: np.ndarray | None = None,
    connections: np.ndarray | None = None,
    catcher_offsets: tuple[int, int] = CATCHER_DEFAULT_OFFSETS,
) -> tuple[WorldSpec, tuple[int, int]]:
    """Build a task's world as EvoGym's env constructor does; return it and the robot's cell.

    `task_id`: a registered id, or a `Task` / `TaskWorld` (one not registered builds too).
    With `body` (and optional `connections`) the robot is added as "robot" at the task's
    cell, between the file's objects and the code-added ones, as EvoGym adds it; without, the
    world holds everything but the robot, and the caller adds it at the returned cell.
    `catcher_offsets` is Catcher-v0's (dx, dy) (a task whose objects follow a drawn offset:
    `TaskWorld.objects_at`); `draw_catcher_offsets` draws one.
    """
    task = task_info(task_id)
    if task.world_spec is not None:
        given = task.world_spec
        world = WorldSpec(given.name, given.objects, given.grid_size)  # a copy: the robot is added to it
    else:
        world = packaged_world(task.world_file)
    world.name = task.task_id
    if body is not None:
        occupied = {cell: spec.name for spec in world.objects for cell in spec.cells()}
        height, width = np.shape(body)
        check_box_free(occupied, ROBOT_NAME, *task.robot_origin, width, height, world.name)
        world.add_from_array(ROBOT_NAME, body, *task.robot_origin, connections=connections)
    extras = task.objects_at(catcher_offsets) if task.objects_at is not None else task.extra_objects
    for obj in extras:
        world.add_object(placed_spec(obj))
    return world, task.robot_origin
