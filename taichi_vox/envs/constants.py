"""The constants that tasks, worlds and the kernels share, each in one place (EvoGym 2.0.0's
values; `envs.tasks` and `kernels` import them, nothing here imports anything)."""

VOXEL_SIZE = 0.1  # simulation units per voxel (EvoGym's BenchmarkBase.VOXEL_SIZE)
EVOGYM_PI = 3.1415926  # the literal Environment::object_orientation_at_time uses for 2*pi - angle
ROBOT_NAME = "robot"  # the name every EvoGym task gives its robot
UNSTABLE_PENALTY = 3.0  # EvoGym: reward -= 3 and terminate when sim.step() reports instability
FALL_PENALTY = 3.0  # the fall_y and flip rules (EvoGym: reward -= 3 and terminate)
GOAL_BONUS = 1.0  # reaching a goal line (the paper's protocol, most tasks)
TRAVERSE_GOAL_BONUS = 2.0  # reaching the goal of EvoGym's traverse.py tasks (UpStepper-v0, Traverser-v0, ...)
BIWALK_REACHED = 2 * VOXEL_SIZE  # BidirectionalWalker-v0: a goal is reached within this (COM x)

UNKNOWN_TASK = "unknown task {task_id!r}; valid ids: {valid}"  # the one message for a bad task id
