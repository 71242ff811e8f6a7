"""EvoGym's tutorial walker task (envs/simple_env.py) registered from the kernel's catalogue:
observation (COM velocity, points relative to the COM), reward (COM x gained per step), +1 and
done past x = 28 voxels, -3 and done on an unstable step, 500 steps -- all computed in the
kernel, as for the built-in tasks. Units are simulation units (0.1 per voxel), as in EvoGym's
BenchmarkBase tasks: observation and reward are the tutorial's times 0.1, the bonuses the same.

Then a task of our own, also computed in the kernel: the same walk, its reward a weighted sum
of two catalogue terms and a term written as a Taichi function (`collapse`), compiled into the
kernel with them. Any of these runs from the command line too:
``tvox evolve --env-module envs/simple_env_kernel.py --env SimpleWalkerSteady-v0 --size 5 --controller fixed``.
"""
import os

import taichi as ti

from taichi_vox import EvoWorld, register_task

WORLD_FILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "world_data",
                          "simple_walker_env.json")
VOXEL = 0.1

SIMPLE_WALKER_KERNEL = register_task(
    "SimpleWalkerKernel-v0",
    world=EvoWorld.from_json(WORLD_FILE),
    robot_origin=(1, 1),
    observation=("vel", "rel"),
    reward="dx",
    terminations={"goal_x": 28 * VOXEL, "goal_bonus": 1.0},
    max_episode_steps=500,
)


@ti.func
def collapse(robot_start, robot_end, object_start, object_end):
    """How much the robot's height (the y extent of its points) shrank during the step, as a
    negative number (0 when it kept or grew its height)."""
    return ti.min(robot_end.height - robot_start.height, 0.0)


# walk right (dx), climbing costs a little (dy, a negative weight), and do not collapse: the
# episode return is the sum over steps of  dx - 0.2 dy + 0.5 collapse  (+1 at the goal line)
SIMPLE_WALKER_STEADY = register_task(
    "SimpleWalkerSteady-v0",
    world=EvoWorld.from_json(WORLD_FILE),
    robot_origin=(1, 1),
    observation=("vel", "rel"),
    reward={"dx": 1.0, "dy": -0.2, collapse: 0.5},
    terminations={"goal_x": 28 * VOXEL, "goal_bonus": 1.0},
    max_episode_steps=500,
)
