"""EvoGym's README example, ported to taichi_vox.

EvoGym 2.0's README (and its examples/gym_test.py) samples a random 5x5 robot, makes Walker-v0
and steps it with random actions forever, resetting when an episode ends, in a window. Here the
imports change (``import taichi_vox`` registers the ids, ``sample_robot`` comes from the top-level
package), the id may stay bare, and the window becomes headless frames (``render_mode="rgb_array"``;
taichi_vox has no "human" viewer). A step budget replaces ``while True``, and the script prints
each episode's length and return.

    python examples/evogym_readme.py                # 1000 steps
    python examples/evogym_readme.py --steps 50     # a tiny budget (the test runs this)
    python examples/evogym_readme.py --frame walker.png   # also save the last frame
"""
import argparse

import gymnasium as gym
import taichi_vox  # noqa: F401  (EvoGym: import evogym.envs -- registers the ids)
from taichi_vox import sample_robot  # EvoGym: from evogym import sample_robot


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="env steps in all (EvoGym's loop runs forever)")
    parser.add_argument("--frame", default=None, help="save the last frame as this PNG")
    args = parser.parse_args()

    body, connections = sample_robot((5,5))
    env = gym.make('Walker-v0', body=body, render_mode='rgb_array')
    env.reset()

    length, total = 0, 0.0
    for _ in range(args.steps):
        action = env.action_space.sample()
        ob, reward, terminated, truncated, info = env.step(action)
        length, total = length + 1, total + reward

        if terminated or truncated:
            print(f"episode: {length} steps, return {total:.3f} ({'terminated' if terminated else 'truncated'})")
            length, total = 0, 0.0
            env.reset()

    if args.frame:
        from PIL import Image

        Image.fromarray(env.render()).save(args.frame)
        print(f"wrote {args.frame}")
    print(f"ran {args.steps} steps; last episode so far: {length} steps, return {total:.3f}")
    env.close()
