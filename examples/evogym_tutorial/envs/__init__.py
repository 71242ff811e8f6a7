# EvoGym 2.0.0 tutorial tutorials/envs/__init__.py (MIT licence, see ../LICENSE.evogym-tutorials), unchanged,
# plus the batched form of the same task for gymnasium.make_vec, and the task registered from the
# kernel's catalogue (taichi_vox only).
import functools

from envs.simple_env import SimpleWalkerEnvClass
from envs.simple_env_batched import SimpleWalkerBatched
from envs.simple_env_kernel import SIMPLE_WALKER_KERNEL  # registers taichi_vox/SimpleWalkerKernel-v0
from gymnasium.envs.registration import register

from taichi_vox.evogym_api import EvoTaskVectorEnv

# register the env using gym's interface
register(
    id = 'SimpleWalkingEnv-v0',
    entry_point = 'envs.simple_env:SimpleWalkerEnvClass',
    max_episode_steps = 500
)

# the batched task: gymnasium.make_vec('SimpleWalkingEnv-v0', num_envs=N, vectorization_mode='vector_entry_point')
register(
    id = 'SimpleWalkingBatched-v0',
    entry_point = 'envs.simple_env:SimpleWalkerEnvClass',
    vector_entry_point = functools.partial(EvoTaskVectorEnv, SimpleWalkerBatched, max_episode_steps=500),
)
