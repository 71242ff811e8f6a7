"""gymnasium API: ``taichi_vox/<EvoGym id>`` for every task, single (`VoxelEnv`) and batched
(`VoxelVectorEnv`, through ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).

`register_envs` runs on ``import taichi_vox``; it only names entry points and reads the task
registry (NumPy-only modules), so it does not import Taichi.
"""
from __future__ import annotations

NAMESPACE = "taichi_vox"


def register_envs() -> None:
    """Register every EvoGym task id under the taichi_vox namespace (idempotent)."""
    from gymnasium.envs.registration import register, registry

    from ..envs.task_worlds import TASK_WORLDS
    from ..envs.tasks.registry import TASKS

    for task_id in TASKS:
        info = TASK_WORLDS[task_id]
        env_id = f"{NAMESPACE}/{task_id}"
        if env_id in registry:
            continue
        register(id=env_id, entry_point="taichi_vox.gym.env:VoxelEnv",
                 vector_entry_point="taichi_vox.gym.vector:VoxelVectorEnv",
                 max_episode_steps=info.max_episode_steps, kwargs={"task_id": task_id})
