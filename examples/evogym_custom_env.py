"""EvoGym's tutorials on taichi_vox: the simulator API and the custom walker env, one env and batched.

    python examples/evogym_custom_env.py [--steps 500] [--envs 64] [--frame frame.png]

From examples/evogym_tutorial (EvoGym's tutorial folder with `evogym` replaced by
`taichi_vox`), it runs:

1. basic_api.py, EvoGym's simulator tutorial (EvoWorld, EvoSim, EvoViewer), for `--steps`;
2. envs/simple_env.py, the tutorial's custom env, through ``gymnasium.make`` with random
   actions, as visualize_simple_env.py does (headless frames instead of a window);
3. the same task written once for N envs (envs/simple_env_batched.py) through
   ``gymnasium.make_vec``: `--envs` environments stepped by one kernel call per step;
4. the same task registered from the kernel's catalogue (envs/simple_env_kernel.py), through
   ``gymnasium.make_vec``: reward and observation computed in the kernel too.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

TUTORIAL = Path(__file__).resolve().parent / "evogym_tutorial"


def run_basic_api(steps: int) -> None:
    """EvoGym's basic_api.py as it is, its loop shortened to `steps`."""
    source = (TUTORIAL / "basic_api.py").read_text().replace("range(500)", f"range({steps})")
    code = compile(source, str(TUTORIAL / "basic_api.py"), "exec")
    namespace: dict = {"__name__": "basic_api"}
    exec(code, namespace)
    sim = namespace["sim"]
    print(f"basic_api: {sim.get_time()} steps, robot COM x "
          f"{np.mean(sim.object_pos_at_time(sim.get_time(), 'robot'), axis=1)[0]:.3f} voxels")


def run_custom_env(steps: int, frame: Path | None) -> None:
    import gymnasium as gym

    import envs  # noqa: F401  (registers SimpleWalkingEnv-v0, as the tutorial does)
    from taichi_vox import sample_robot

    body, connections = sample_robot((5, 5))
    env = gym.make("SimpleWalkingEnv-v0", body=body, render_mode="img")
    env.reset(seed=0)
    total, episodes = 0.0, 0
    for _ in range(steps):
        ob, reward, terminated, truncated, info = env.step(env.action_space.sample())
        total += reward
        if terminated or truncated:
            env.reset()
            episodes += 1
    image = env.render()
    if frame is not None:
        from PIL import Image

        Image.fromarray(image).save(frame)
    env.close()
    print(f"SimpleWalkingEnv-v0: {steps} steps, {episodes} episode(s) ended, reward {total:.3f}, "
          f"frame {image.shape}")


def run_batched(steps: int, num_envs: int, env_id: str) -> None:
    import gymnasium as gym

    import envs  # noqa: F401  (registers SimpleWalkingBatched-v0 and taichi_vox/SimpleWalkerKernel-v0)

    body = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
    vec = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                       body=body)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    returns = np.zeros(num_envs)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = vec.step(rng.uniform(0.6, 1.6, size=vec.action_space.shape))
        returns += reward
    elapsed = time.perf_counter() - start
    vec.close()
    print(f"{env_id}: {num_envs} envs x {steps} steps in {elapsed:.2f} s "
          f"({num_envs * steps / elapsed:,.0f} env steps/s), mean reward {returns.mean():.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--frame", type=Path, default=None, help="save the custom env's last frame (PNG)")
    args = ap.parse_args(argv)
    frame = None if args.frame is None else args.frame.resolve()
    os.chdir(TUTORIAL)  # the tutorials open world_data/... from their own folder
    sys.path.insert(0, str(TUTORIAL))
    run_basic_api(args.steps)
    run_custom_env(args.steps, frame)
    run_batched(args.steps, args.envs, "SimpleWalkingBatched-v0")
    run_batched(args.steps, args.envs, "taichi_vox/SimpleWalkerKernel-v0")
    return 0


if __name__ == "__main__":
    sys.exit(main())
