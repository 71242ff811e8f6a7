"""Record the reference rollouts that tests/envs/test_tasks_manipulation.py replays.

Run from the repository root with the Python of the EvoGym 2.0.0 venv (needs numpy, gymnasium,
evogym; imports bench/evogym_task_oracle.py, never taichi_vox)::

    /work/evogym_venv/bin/python tests/data/evogym_tasks/manip_record.py

For each of the ten manipulation tasks and four shape tasks: two hand-made bodies, 30 steps of
seeded uniform random actions in [0.5, 1.7] (EvoGym clips to [0.6, 1.6]), one EvoGym rollout per
child process. Each task's file (``manip_<task>.npz`` / ``shape_<task>.npz``) keeps only what the
task functions read: the robot's and the task object's (package / beam) point positions and
velocities in simulation units (0.1 per voxel, float64) at every snapshot, and EvoGym's
observations, rewards, termination and instability flags, plus the randomness EvoGym drew
(Catcher-v0's offsets, BidirectionalWalker-v0's goals) so the replay can inject it.

Seeds: BidirectionalWalker-v0 uses random.seed 1 (first goal x = 35, reached on step 1) and 11
(goals 36 then 35: two goals passed in one step), so goal advancing and chaining are replayed.
"""
from __future__ import annotations

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "..", "bench"))
import evogym_task_oracle as oracle  # noqa: E402

BODIES = (
    np.array([[3, 3, 3, 3],
              [3, 1, 2, 3],
              [4, 0, 0, 4],
              [3, 0, 0, 3]]),
    np.array([[2, 4, 4],
              [3, 3, 1],
              [3, 0, 3]]),
)
MANIP = ("Carrier-v0", "Carrier-v1", "Pusher-v0", "Pusher-v1", "Thrower-v0", "Catcher-v0",
         "BeamToppler-v0", "BeamSlider-v0", "Lifter-v0", "BidirectionalWalker-v0")
SHAPE = ("AreaMaximizer-v0", "AreaMinimizer-v0", "WingspanMazimizer-v0", "HeightMaximizer-v0")
OBJECT = {"Carrier-v0": "package", "Carrier-v1": "package", "Pusher-v0": "package", "Pusher-v1": "package",
          "Thrower-v0": "package", "Catcher-v0": "package", "Lifter-v0": "package",
          "BeamToppler-v0": "beam", "BeamSlider-v0": "beam"}
SEEDS = {"BidirectionalWalker-v0": (1, 11)}
STEPS = 30


def rows_for(task: str) -> list[dict]:
    rows = []
    for k, body in enumerate(BODIES):
        seed = SEEDS.get(task, (3, 4))[k]
        n_act = int(np.isin(body, (3, 4)).sum())
        acts = np.random.default_rng(1000 * k + seed).uniform(0.5, 1.7, size=(STEPS, n_act))
        rows.append(dict(task=task, body=body, connections=None, steps=STEPS, actions=acts, seed=seed,
                         label=f"body{k}"))
    return rows


def compact(task: str, res: dict, n_rows: int) -> dict:
    out = {"task": np.array(task), "evogym_version": res["evogym_version"], "n_rows": np.int64(n_rows)}
    obj = OBJECT.get(task)
    for i in range(n_rows):
        if str(res["status"][i]) != "ok":
            raise RuntimeError(f"{task} row {i}: {res['status'][i]} {res['message'][i]}")
        names = [str(n) for n in res[f"object_names_{i}"]]
        counts = np.asarray(res[f"object_n_points_{i}"])
        starts = np.concatenate([[0], np.cumsum(counts)])

        def block(name, key):
            j = names.index(name)
            return np.asarray(res[f"{key}_{i}"])[:, starts[j]:starts[j + 1]]

        out[f"{i}_robot_pos"] = block("robot", "pos")
        out[f"{i}_robot_vel"] = block("robot", "vel")
        if obj is not None:
            out[f"{i}_object_pos"] = block(obj, "pos")
            out[f"{i}_object_vel"] = block(obj, "vel")
        for key in ("obs", "reward", "terminated", "truncated", "unstable", "time", "orientation",
                    "offsets", "goals", "current_goal"):
            out[f"{i}_{key}"] = np.asarray(res[f"{key}_{i}"])
        out[f"{i}_n_actuators"] = np.int64(res["n_actuators"][i])
        out[f"{i}_obs_dim"] = np.int64(res["obs_dim"][i])
        out[f"{i}_seed"] = np.int64(res["seeds"][i])
    if obj is not None:
        out["object"] = np.array(obj)
    return out


def main() -> int:
    tasks = sys.argv[1:] or list(MANIP + SHAPE)
    for task in tasks:
        rows = rows_for(task)
        res = oracle.run_job(rows, workers=2, timeout=120.0, quiet=True)
        prefix = "manip_" if task in MANIP else "shape_"
        path = os.path.join(HERE, f"{prefix}{task}.npz")
        np.savez_compressed(path, **compact(task, res, len(rows)))
        print(f"{task}: {os.path.getsize(path) / 1024:.1f} KiB", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
