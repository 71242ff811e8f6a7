"""A world of your own with a movable box: which random robots push it furthest?

The world is data (`WorldSpec`, EvoGym's world-file format): a flat ground and a 2x2 rigid box
resting on it a few voxels ahead of the robot. `taichi_vox.evaluate` scores a whole population of
random 5x5 bodies in this world in one kernel call (the paper's fitness: how far the robot's
centre of mass moves, under the fixed controller's square wave); the best few are then replayed
with `rollout_points`, which records every object's points after each step, to see how far
each one moved the box.

    python examples/custom_world_box.py                          # 256 robots, 300 steps
    python examples/custom_world_box.py --robots 8 --steps 40    # a tiny budget (the test runs this)
    python examples/custom_world_box.py --plot box.png           # the box's x over the episode
"""
import argparse

import numpy as np

import taichi_vox as tv
from taichi_vox.envs.world_file import WorldSpec
from taichi_vox.envs.worlds import world_from_spec
from taichi_vox.evaluation import rollout_points

VOXEL = 0.1  # simulation units per voxel


def box_world(box_col: int = 8):
    spec = WorldSpec("box-push")
    spec.add_from_array("ground", np.full((1, 60), 5), 0, 0)  # fixed cells: the floor
    spec.add_from_array("box", np.ones((2, 2), dtype=int), box_col, 1)  # movable rigid cells, on the floor
    return world_from_spec(spec, robot_origin=(1, 1))  # the robot's bottom-left cell


def square_wave(n_steps: int, n_actuators: int) -> np.ndarray:
    """The fixed controller's multipliers: 0.6 and 1.6 in turn, 5 env steps each."""
    level = np.where((np.arange(n_steps) // 5) % 2 == 0, 0.6, 1.6)
    return np.repeat(level[:, None], n_actuators, axis=1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=256)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--top", type=int, default=4, help="best robots replayed to measure the box")
    parser.add_argument("--plot", default=None, help="save the box's x over time as this PNG")
    parser.add_argument("--arch", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    world = box_world()
    rng = np.random.default_rng(args.seed)
    bodies = [tv.sample_robot((5, 5), rng=rng)[0].astype(int) for _ in range(args.robots)]
    res = tv.evaluate(bodies, env=world, controller="fixed", steps=args.steps, arch=args.arch)
    print(f"scored {len(bodies)} robots in one batch: best fitness {res.fitness.max():.3f}, "
          f"median {np.median(res.fitness):.3f}")

    best = np.argsort(-res.fitness)[:args.top]
    chosen = [bodies[i] for i in best]
    n_act = max(int(np.isin(b, (3, 4)).sum()) for b in chosen)
    actions = np.repeat(square_wave(args.steps, n_act)[None], len(chosen), axis=0)
    replay = rollout_points(chosen, world, actions, arch=args.arch)
    box_x = np.nanmean(replay.points["box"][:, :, :, 0], axis=2)  # (robots, steps + 1)
    for rank, (i, x) in enumerate(zip(best, box_x)):
        moved = (x[np.isfinite(x)][-1] - x[0]) / VOXEL
        print(f"#{rank + 1}: robot {i}, fitness {res.fitness[i]:.3f}, box moved {moved:+.2f} voxels")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3))
        for rank, x in enumerate(box_x):
            ax.plot((x - x[0]) / VOXEL, label=f"#{rank + 1}")
        ax.set(xlabel="env step", ylabel="box displacement (voxels)", title="box pushed by the best robots")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
