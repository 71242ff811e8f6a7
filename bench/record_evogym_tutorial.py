"""Record EvoGym 2.0.0's values for its two tutorials, for tests/evogym_api/test_tutorial_parity.py.

    python bench/record_evogym_tutorial.py [--out tests/data/evogym_tutorial.npz]

The EvoGym side runs in the EvoGym venv, in a child process with a timeout (EvoGym can crash a
long-lived process), from a copy of the tutorials' folder (examples/evogym_tutorial: its world
files, and EvoGym's own tutorial code, which the child imports from `--tutorials`). It runs:

* basic_api.py's calls, seeded (``random.seed``, ``np.random.seed``: `sample_robot` draws from
  ``random``, the actions from ``np.random``), for `STEPS` steps: every step's robot and box
  points, velocities and orientations, the unstable flags, and at the end the positions at
  earlier times (EvoGym's history);
* envs/simple_env.py's SimpleWalkerEnvClass with the walker body below and seeded uniform
  actions, one episode (500 steps, the tutorial's registration, or until done): observations,
  rewards, and EvoGymBase's other helpers (COM, orientation, floor and ceiling sight);
* a column body driven by a 0.6 / 1.6 wave until it goes unstable: the flags, the time and
  the robot's points the readers see after the unstable step.

The arrays are written to `--out` (plain arrays, no pickles).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "tests" / "data" / "evogym_tutorial.npz"
DEFAULT_VENV_PYTHON = Path("/work/evogym_venv/bin/python")
DEFAULT_TUTORIALS = Path("/work/shared/anchors/evogym-tutorials")
BASIC_SEED = 3
BASIC_STEPS = 100
HISTORY_TIMES = (0, 1, 37, 99)
WALKER_SEED = 11
EPISODE_STEPS = 500
WALKER_BODY = [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]
SIGHT = 2  # get_floor_obs / get_ceil_obs sight_dist
COLUMN_BODY = [[2, 4]] * 7  # goes unstable under a 0.6 / 1.6 wave of period 10 (step 44)
COLUMN_STEPS = 200


def column_wave(t: int) -> float:
    return 0.6 if (t // 10) % 2 == 0 else 1.6


def child(out: str, tutorials: str) -> None:
    """The EvoGym side (runs in the EvoGym venv, cwd = a folder holding world_data/)."""
    import os
    import random

    import numpy as np
    from evogym import EvoSim, EvoWorld, sample_robot

    sys.path.insert(0, tutorials)
    from envs.simple_env import SimpleWalkerEnvClass

    rec = {}
    # --- basic_api.py ---------------------------------------------------------------------
    random.seed(BASIC_SEED)
    np.random.seed(BASIC_SEED)
    world = EvoWorld.from_json(os.path.join("world_data", "simple_environment.json"))
    robot_structure, robot_connections = sample_robot((5, 5))
    world.add_from_array(name="robot", structure=robot_structure, x=3, y=1, connections=robot_connections)
    sim = EvoSim(world)
    sim.reset()
    rows = {k: [] for k in ("robot_pos", "robot_vel", "box_pos", "box_vel", "robot_ort", "box_ort", "all_pos")}

    def grab():
        t = sim.get_time()
        rows["robot_pos"].append(sim.object_pos_at_time(t, "robot"))
        rows["robot_vel"].append(sim.object_vel_at_time(t, "robot"))
        rows["box_pos"].append(sim.object_pos_at_time(t, "box"))
        rows["box_vel"].append(sim.object_vel_at_time(t, "box"))
        rows["robot_ort"].append(sim.object_orientation_at_time(t, "robot"))
        rows["box_ort"].append(sim.object_orientation_at_time(t, "box"))
        rows["all_pos"].append(sim.pos_at_time(t))

    grab()
    actions, unstable, times = [], [], []
    for _ in range(BASIC_STEPS):
        action = np.random.uniform(low=0.6, high=1.6, size=(sim.get_dim_action_space("robot"),))
        sim.set_action("robot", action)
        unstable.append(sim.step())
        times.append(sim.get_time())
        actions.append(action)
        grab()
    rec.update({f"basic_{k}": np.asarray(v) for k, v in rows.items()})
    rec["basic_structure"] = robot_structure
    rec["basic_connections"] = robot_connections
    rec["basic_actions"] = np.asarray(actions)
    rec["basic_unstable"] = np.asarray(unstable)
    rec["basic_times"] = np.asarray(times)
    rec["basic_actuators"] = sim.get_actuator_indices("robot")
    rec["basic_history_times"] = np.asarray(HISTORY_TIMES)
    rec["basic_history_pos"] = np.stack([sim.pos_at_time(t) for t in HISTORY_TIMES])
    rec["basic_history_vel"] = np.stack([sim.vel_at_time(t) for t in HISTORY_TIMES])
    # --- envs/simple_env.py -----------------------------------------------------------------
    body = np.array(WALKER_BODY)
    env = SimpleWalkerEnvClass(body)
    rng = np.random.default_rng(WALKER_SEED)
    obs, _ = env.reset()
    helper_rows = {k: [] for k in ("obs", "pos_com", "vel_com", "ort", "floor", "ceil")}

    def helpers(o):
        helper_rows["obs"].append(o)
        helper_rows["pos_com"].append(env.get_pos_com_obs("robot"))
        helper_rows["vel_com"].append(env.get_vel_com_obs("robot"))
        helper_rows["ort"].append(env.get_ort_obs("robot"))
        helper_rows["floor"].append(env.get_floor_obs("robot", ["ground"], SIGHT))
        helper_rows["ceil"].append(env.get_ceil_obs("robot", ["ground"], SIGHT))

    helpers(obs)
    walker_actions, rewards, dones = [], [], []
    for _ in range(EPISODE_STEPS):
        action = rng.uniform(0.6, 1.6, size=env.action_space.shape)
        obs, reward, done, _, _ = env.step(action)
        walker_actions.append(action)
        rewards.append(reward)
        dones.append(done)
        helpers(obs)
        if done:
            break
    rec.update({f"walker_{k}": np.asarray(v) for k, v in helper_rows.items()})
    rec["walker_body"] = body
    rec["walker_actions"] = np.asarray(walker_actions)
    rec["walker_rewards"] = np.asarray(rewards)
    rec["walker_dones"] = np.asarray(dones)
    # --- an unstable step: the flag, the time, and what the readers see after it -------------------
    world = EvoWorld.from_json(os.path.join("world_data", "simple_walker_env.json"))
    world.add_from_array("robot", np.array(COLUMN_BODY), 1, 1)
    sim = EvoSim(world)
    flags = []
    for t in range(COLUMN_STEPS):
        sim.set_action("robot", np.full(sim.get_dim_action_space("robot"), column_wave(t)))
        flags.append(sim.step())
        if flags[-1]:
            break
    rec["column_unstable"] = np.asarray(flags)
    rec["column_time"] = np.asarray(sim.get_time())
    rec["column_pos"] = sim.object_pos_at_time(sim.get_time(), "robot")
    np.savez_compressed(out, **rec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--python", type=Path, default=DEFAULT_VENV_PYTHON, help="the EvoGym venv's python")
    ap.add_argument("--tutorials", type=Path, default=DEFAULT_TUTORIALS,
                    help="EvoGym's tutorials folder (its envs/simple_env.py is imported)")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--child", type=str, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        child(args.child, str(args.tutorials))
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([str(args.python), str(Path(__file__).resolve()), "--child", str(args.out.resolve()),
                           "--tutorials", str(args.tutorials.resolve())],
                          cwd=ROOT / "examples" / "evogym_tutorial", capture_output=True, text=True,
                          timeout=args.timeout)
    if proc.returncode != 0:
        print(f"EvoGym child failed (exit {proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}",
              file=sys.stderr)
        return 1
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
