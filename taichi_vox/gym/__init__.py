"""gymnasium API: ``taichi_vox/<EvoGym id>`` for every task, single (`VoxelEnv`) and batched
(`VoxelVectorEnv`, through ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).

`register_envs` runs on ``import taichi_vox``; it only names entry points and reads the task
registry (NumPy-only modules), so it does not import Taichi.

Bare ids. EvoGym registers its tasks under bare ids (``Walker-v0``); so does this, for code that
ports by changing only its imports, but never over an id already registered: with
``import evogym.envs`` before ``import taichi_vox`` the bare ids stay EvoGym's, and an
``import evogym.envs`` afterwards takes them over (gymnasium warns once per id that it overrides
them). ``taichi_vox/<id>`` is always this package's.
"""
from __future__ import annotations

NAMESPACE = "taichi_vox"


def register_envs() -> None:
    """Register every EvoGym task id under the taichi_vox namespace, and bare where the bare id
    is free (idempotent)."""
    from gymnasium.envs.registration import register, registry

    from ..envs.tasks.registry import TASKS

    for task_id, task in TASKS.items():
        info = task.world
        for env_id in (f"{NAMESPACE}/{task_id}", task_id):
            if env_id in registry:
                continue
            register(id=env_id, entry_point="taichi_vox.gym.env:make_env",
                     vector_entry_point="taichi_vox.gym.vector:VoxelVectorEnv",
                     max_episode_steps=info.max_episode_steps, kwargs={"task_id": task_id})

