"""EvoGym's tutorial walker task (envs/simple_env.py) registered from the kernel's catalogue:
observation (COM velocity, points relative to the COM), reward (COM x gained per step), +1 and
done past x = 28 voxels, -3 and done on an unstable step, 500 steps -- all computed in the
kernel, as for the built-in tasks. Units are simulation units (0.1 per voxel), as in EvoGym's
BenchmarkBase tasks: observation and reward are the tutorial's times 0.1, the bonuses the same.
"""
import os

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
