"""EvoGym 2.0.0's shape-change tasks (``evogym/envs/change_shape.py``) as data.

=====================  ==============
task id                EvoGym class
=====================  ==============
AreaMaximizer-v0       MaximizeShape
AreaMinimizer-v0       MinimizeShape
WingspanMazimizer-v0   MaximizeXShape  (EvoGym's spelling)
HeightMaximizer-v0     MaximizeYShape
=====================  ==============

All four start the robot at cell (7, 1) of the ShapeChange world; episodes last 600 steps
(HeightMaximizer-v0: 500). All four observe only ``rel`` (the robot's points minus its COM, all x offsets then all y
offsets: 2 n entries for n points) and terminate only on instability (reward -3). Simulation
units (0.1 per voxel); 0 = at the step's start (``view.before``), 1 = at its end.

Areas are EvoGym's: the area of the convex hull of all the robot's points (EvoGym finds the hull
with a gift-wrapping march from the leftmost point and sums the shoelace formula over it). Here
the hull is found by gift wrapping too, one hull vertex per iteration for all environments at
once; where points are collinear on a hull edge EvoGym may keep them as vertices and this code
skips them, which changes the area by rounding only. Extents are max - min of the points' x
(wingspan) or y (height).
"""
from __future__ import annotations

from .base import ObsPart, RewardRule, Task, TaskWorld


def _task(task_id: str, reward_doc: str, kind: str, max_episode_steps: int = 600) -> Task:
    return Task(
        task_id=task_id, observation=(ObsPart("rel"),), rule=RewardRule(kind),
        world=TaskWorld(task_id, "ShapeChange", (7, 1), max_episode_steps),
        description=(f"{task_id}\n"
                     f"  observation  [rel (2n)]  size 2n\n"
                     f"  reward       {reward_doc}; -3 if unstable\n"
                     f"  terminated   unstable"),
    )


SHAPE_TASKS: dict[str, Task] = {
    "AreaMaximizer-v0": _task("AreaMaximizer-v0", "10 (hull area_1 - hull area_0)", "area_max"),
    "AreaMinimizer-v0": _task("AreaMinimizer-v0", "10 (hull area_0 - hull area_1)", "area_min"),
    "WingspanMazimizer-v0": _task("WingspanMazimizer-v0",
                                  "x extent_1 - x extent_0 (max - min of the points' x)", "wingspan"),
    "HeightMaximizer-v0": _task("HeightMaximizer-v0",
                                "y extent_1 - y extent_0", "height", max_episode_steps=500),
}

__all__ = ["SHAPE_TASKS"]
