"""stable-baselines3's PPO on a batched taichi_vox environment (`gymnasium.make_vec`), through
the VecEnv adapter `taichi_vox.gym.sb3.SB3VecEnv`: SB3 steps every environment of the batch in
one kernel call, and its policy runs on (num_envs, obs) batches.

    pip install stable-baselines3
    python examples/sb3_ppo_make_vec.py                       # 64 envs, 200 000 timesteps
    python examples/sb3_ppo_make_vec.py --single              # the same PPO on gym.make (one env)
    python examples/sb3_ppo_make_vec.py --envs 4 --timesteps 256 --n-steps 32   # a tiny budget

It prints the training speed (timesteps/s, compile included) and the deterministic policy's
return over one episode, as EvoGym's PPO examples evaluate it. The robot is the 5x5 biped of the
paper's Walker runs. Actions are rescaled to [-1, 1] for the policy (gymnasium's RescaleAction):
SB3's Gaussian policy starts with mean 0, which in the env's own [0.6, 1.6] would be clipped
to 0.6 on every actuator.
"""
import argparse
import time

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import taichi_vox  # noqa: F401  (registers the ids)
from taichi_vox.gym.sb3 import SB3VecEnv

BIPED = np.array([[3, 3, 3, 3, 3],
                  [3, 3, 3, 3, 3],
                  [3, 3, 0, 3, 3],
                  [3, 3, 0, 3, 3],
                  [3, 3, 0, 3, 3]])


def evaluate(model, env_id: str, arch: str) -> float:
    """Return of one episode under the deterministic policy."""
    env = gym.wrappers.RescaleAction(gym.make(env_id, body=BIPED, arch=arch), -1.0, 1.0)
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        total, done = total + reward, terminated or truncated
    return total


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="taichi_vox/Walker-v0")
    parser.add_argument("--envs", type=int, default=64, help="environments in the batch")
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--n-steps", type=int, default=128, help="PPO rollout length per environment")
    parser.add_argument("--single", action="store_true", help="one env through gym.make (SB3's usual set-up)")
    parser.add_argument("--arch", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    start = time.perf_counter()
    if args.single:
        venv = DummyVecEnv([lambda: gym.wrappers.RescaleAction(gym.make(args.env, body=BIPED, arch=args.arch),
                                                               -1.0, 1.0)])
        kwargs = dict(n_steps=args.n_steps, batch_size=min(64, args.n_steps))
    else:
        batch = gym.make_vec(args.env, num_envs=args.envs, vectorization_mode="vector_entry_point",
                             body=BIPED, arch=args.arch, autoreset_mode="same_step")
        venv = SB3VecEnv(gym.wrappers.vector.RescaleAction(batch, -1.0, 1.0))
        rollout = args.envs * args.n_steps
        kwargs = dict(n_steps=args.n_steps, batch_size=min(2048, rollout), n_epochs=4)
    model = PPO("MlpPolicy", venv, learning_rate=3e-4, clip_range=0.1, ent_coef=0.01, seed=args.seed, **kwargs)
    model.learn(total_timesteps=args.timesteps)
    wall = time.perf_counter() - start
    steps = model.num_timesteps
    where = "1 env (gym.make)" if args.single else f"{args.envs} envs (make_vec)"
    print(f"PPO on {args.env}, {where}: {steps} timesteps in {wall:.1f} s = {steps / wall:.0f} timesteps/s")
    print(f"deterministic policy's episode return: {evaluate(model, args.env, args.arch):.3f}")


if __name__ == "__main__":
    main()
