"""Python calls per gymnasium step: cProfile over 17 steps of `VoxelVectorEnv` after 3 warm-up
steps, 64 environments (biped body, seeded random actions), on every task (a table, one row
per task, grouped by family; Catcher-v0 in one batch like the rest).

    python bench/step_calls.py [--envs 64] [--tasks all|A,B] [--limit 150]

A step is one kernel call plus one copy of its output rows (`taichi_vox.gym.vector`); the
count is cProfile's (every Python function and builtin called, Taichi's launch included). A
row passes when its calls per step are at most --limit. Also gives the wall time per step
under the profiler (noisy: a shared machine).
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time

import numpy as np

BIPED = np.array([[3, 3, 3], [3, 0, 3]])
WARMUP, PROFILED = 3, 17


def family(task_id: str) -> str:
    from taichi_vox.envs.tasks.locomotion import LOCOMOTION_SPECS
    from taichi_vox.envs.tasks.manipulation import MANIPULATION_TASKS

    return "locomotion" if task_id in LOCOMOTION_SPECS else "manipulation" if task_id in MANIPULATION_TASKS \
        else "shape"


def calls_per_step(task_id: str, n_envs: int, seed: int = 0) -> tuple[float, float]:
    from taichi_vox.gym.vector import VoxelVectorEnv

    env = VoxelVectorEnv(task_id, n_envs, body=BIPED, arch="cpu")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = [rng.uniform(0.6, 1.6, size=env.action_space.shape) for _ in range(WARMUP + PROFILED)]
    for a in actions[:WARMUP]:
        env.step(a)
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    for a in actions[WARMUP:]:
        env.step(a)
    profile.disable()
    wall = (time.perf_counter() - t0) / PROFILED
    stats = pstats.Stats(profile)
    return stats.total_calls / PROFILED, wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--tasks", default="all", help="all, or comma-separated task ids")
    ap.add_argument("--limit", type=float, default=150)
    args = ap.parse_args(argv)
    from taichi_vox.envs.task_worlds import TASK_IDS
    from taichi_vox.kernels.runtime import ensure_runtime

    ensure_runtime("cpu")
    tasks = list(TASK_IDS) if args.tasks == "all" else args.tasks.split(",")
    bad = [t for t in tasks if t not in TASK_IDS]
    if bad:
        ap.error(f"unknown tasks {bad}")
    tasks.sort(key=lambda t: ("locomotion", "manipulation", "shape").index(family(t)))
    print(f"Python calls per VoxelVectorEnv.step at {args.envs} environments (cProfile over {PROFILED} steps "
          f"after {WARMUP} warm-up steps; biped body; CPU)\n")
    print("| family | task | calls per step | ms per step (profiled) | <= {:g} |".format(args.limit))
    print("|---|---|---:|---:|---|")
    worst = 0.0
    for task in tasks:
        calls, wall = calls_per_step(task, args.envs)
        worst = max(worst, calls)
        print(f"| {family(task)} | {task} | {calls:.1f} | {wall * 1e3:.2f} | {'yes' if calls <= args.limit else 'NO'} |",
              flush=True)
    print(f"\nmost calls per step: {worst:.1f} (limit {args.limit:g})")
    return 0 if worst <= args.limit else 1


if __name__ == "__main__":
    sys.exit(main())
