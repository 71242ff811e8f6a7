"""Reference rollouts in EvoGym 2.0.0 -- the oracle the taichi_vox parity checks compare against.

Run with the Python of a venv that has ``evogym==2.0.0`` installed (this file never imports
taichi_vox, and needs only numpy, gymnasium and evogym)::

    python bench/evogym_oracle.py JOB.npz RESULT.npz [--workers K] [--record-points S]

JOB.npz holds
  * ``bodies``: either an object array of (h, w) int matrices, or a padded int array
    (N, Hmax, Wmax) together with ``shapes`` (N, 2) giving each body's (h, w) (the body is the
    top-left ``h x w`` block);
  * ``env``: "walker" / "bridge" (or the gym ids "Walker-v0" / "BridgeWalker-v0");
  * ``steps``: episode length limit in env steps (<= 500, EvoGym's TimeLimit);
  * optional ``actions``: (N, steps, A) target length multipliers per env step, in actuator
    scan order (only the first n_actuators columns of a row are used). Without it the fixed
    controller is used: 0.6 for env steps 0-4, 1.6 for 5-9, ... (EvoGym 2.0.0 clips actions to
    [0.6, 1.6] and uses them as they are).

RESULT.npz holds, per body i
  * ``com`` (N, steps+1, 2): COM (mean of robot points, simulation units) at reset and after
    every env step; an unstable step repeats the previous row (EvoGym keeps the old snapshot);
    NaN after the episode ended;
  * ``steps_simulated`` (N,): env steps taken, the terminating one included;
  * ``reached_goal``, ``unstable`` (N,) bool;
  * ``reward_sum`` (N,): the environment's summed reward (dx + goal bonus - 3 if unstable);
  * ``fitness`` (N,): research fitness reward_sum - 0.05 * ceil(steps_simulated / 5) + 5;
  * ``n_actuators``, ``n_points`` (N,), ``body_wall_s`` (N,): seconds per rollout;
  * ``wall_s``: total wall time of all rollouts (scalar), ``env_steps_per_s``: total env
    steps / wall_s, ``workers``;
  * with ``--record-points S``: ``points`` (N, S+1, 2, Pmax) all robot point positions
    (simulation units, EvoGym's point order) at reset and after each of the first S env steps,
    NaN-padded.

The per-step action is computed in one place, :func:`compute_action`; a closed-loop (e.g.
neural network) controller only needs a new ``Controller`` kind there, it gets the env.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import math
import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

ENV_IDS = {"walker": "Walker-v0", "bridge": "BridgeWalker-v0"}
GOAL_X = {"Walker-v0": 99 * 0.1, "BridgeWalker-v0": 60 * 0.1}
DECISION_PERIOD = 5
DECISION_COST = 0.05
FITNESS_SHIFT = 5.0
MAX_STEPS = 500


# ----------------------------------------------------------------------------- controllers
@dataclass
class Controller:
    """What drives the actuators of one rollout.

    kind "fixed": alternate 0.6 / 1.6 every 5 env steps, starting contracted.
    kind "open_loop": ``actions[t, :n_actuators]`` at env step t.
    Further kinds (e.g. a neural network reading ``env``'s observation) go in compute_action.
    """

    kind: str
    actions: np.ndarray | None = None  # (steps, A) for open_loop
    params: object = None  # room for a closed-loop controller's parameters


def compute_action(ctrl: Controller, t: int, env, n_actuators: int) -> np.ndarray:
    """Target length multipliers (n_actuators,) sent to ``env.step`` at env step ``t``.

    ``env`` is the unwrapped EvoGym environment in its state before step ``t`` (so a closed
    loop controller can read ``env.object_pos_at_time(env.get_time(), "robot")`` etc.).
    """
    if ctrl.kind == "fixed":
        value = 0.6 if (t // DECISION_PERIOD) % 2 == 0 else 1.6
        return np.full(n_actuators, value, dtype=np.float64)
    if ctrl.kind == "open_loop":
        return np.array(ctrl.actions[t, :n_actuators], dtype=np.float64)
    raise ValueError(f"unknown controller kind {ctrl.kind!r}")


# ----------------------------------------------------------------------------- rollout
def _env_id(env: str) -> str:
    env = str(env)
    if env in ENV_IDS:
        return ENV_IDS[env]
    if env in GOAL_X:
        return env
    raise ValueError(f"unknown env {env!r}: expected one of {sorted(ENV_IDS) + sorted(GOAL_X)}")


def rollout(body: np.ndarray, env_name: str, steps: int, ctrl: Controller, record_points: int = 0) -> dict:
    """One EvoGym episode of at most ``steps`` env steps; returns the per-body record."""
    import gymnasium
    import evogym.envs  # noqa: F401  (registers the environments)

    env_id = _env_id(env_name)
    goal_x = GOAL_X[env_id]
    t0 = time.perf_counter()
    wrapped = gymnasium.make(env_id, body=np.asarray(body, dtype=np.int64))
    wrapped.reset(seed=0)
    env = wrapped.unwrapped
    n_act = int(env.get_actuator_indices("robot").size)

    def positions():
        # BenchmarkBase.object_pos_at_time already rescales to simulation units (x 0.1),
        # exactly as the env's own reward and goal test see them.
        return np.asarray(env.object_pos_at_time(env.get_time(), "robot"), dtype=np.float64)

    pos = positions()
    n_points = pos.shape[1]
    com = np.full((steps + 1, 2), np.nan)
    com[0] = pos.mean(axis=1)
    pts = None
    if record_points:
        pts = np.full((record_points + 1, 2, n_points), np.nan)
        pts[0] = pos
    reward_sum = 0.0
    unstable = goal = False
    n = 0
    sink = io.StringIO()
    for t in range(steps):
        action = compute_action(ctrl, t, env, n_act)
        time_before = env.get_time()
        with contextlib.redirect_stdout(sink):  # EvoGym prints a warning on instability
            _obs, reward, terminated, truncated, _info = wrapped.step(action)
        n = t + 1
        reward_sum += float(reward)
        pos = positions()
        com[n] = pos.mean(axis=1)
        if pts is not None and n <= record_points:
            pts[n] = pos
        # an unstable sim.step does not advance the time (no snapshot written)
        unstable = env.get_time() == time_before
        goal = bool(com[n, 0] > goal_x)
        if terminated or truncated or unstable or goal:
            break
    wrapped.close()
    decisions = math.ceil(n / DECISION_PERIOD)
    out = dict(
        com=com, steps_simulated=n, reached_goal=goal, unstable=unstable, reward_sum=reward_sum,
        fitness=reward_sum - DECISION_COST * decisions + FITNESS_SHIFT,
        n_actuators=n_act, n_points=n_points, body_wall_s=time.perf_counter() - t0,
    )
    if pts is not None:
        out["points"] = pts
    return out


# ----------------------------------------------------------------------------- job I/O
def load_job(path: str):
    job = np.load(path, allow_pickle=True)
    raw = job["bodies"]
    if raw.dtype == object:
        bodies = [np.asarray(b, dtype=np.int64) for b in raw]
    else:
        shapes = job["shapes"] if "shapes" in job.files else np.array([raw.shape[1:]] * len(raw))
        bodies = [np.asarray(raw[i, :h, :w], dtype=np.int64) for i, (h, w) in enumerate(shapes)]
    env = str(job["env"])
    steps = int(job["steps"])
    if not 1 <= steps <= MAX_STEPS:
        raise ValueError(f"steps must be in 1..{MAX_STEPS} (EvoGym's time limit), got {steps}")
    actions = job["actions"] if "actions" in job.files else None
    if actions is not None:
        actions = np.asarray(actions, dtype=np.float64)
        if actions.ndim != 3 or actions.shape[0] != len(bodies) or actions.shape[1] < steps:
            raise ValueError(f"actions must be (N={len(bodies)}, steps={steps}, A), got {actions.shape}")
    return bodies, env, steps, actions


def _task(args):
    i, body, env, steps, actions, record_points = args
    ctrl = Controller("fixed") if actions is None else Controller("open_loop", actions)
    return i, rollout(body, env, steps, ctrl, record_points)


def run_job(bodies, env, steps, actions=None, workers=1, record_points=0) -> dict:
    N = len(bodies)
    tasks = [(i, bodies[i], env, steps, None if actions is None else actions[i], record_points)
             for i in range(N)]
    t0 = time.perf_counter()
    if workers > 1:
        with mp.get_context("fork").Pool(workers) as pool:
            results = dict(pool.imap_unordered(_task, tasks, chunksize=1))
    else:
        results = dict(_task(t) for t in tasks)
    wall = time.perf_counter() - t0
    recs = [results[i] for i in range(N)]
    out = {
        "com": np.stack([r["com"] for r in recs]),
        "steps_simulated": np.array([r["steps_simulated"] for r in recs], dtype=np.int64),
        "reached_goal": np.array([r["reached_goal"] for r in recs], dtype=bool),
        "unstable": np.array([r["unstable"] for r in recs], dtype=bool),
        "reward_sum": np.array([r["reward_sum"] for r in recs]),
        "fitness": np.array([r["fitness"] for r in recs]),
        "n_actuators": np.array([r["n_actuators"] for r in recs], dtype=np.int64),
        "n_points": np.array([r["n_points"] for r in recs], dtype=np.int64),
        "body_wall_s": np.array([r["body_wall_s"] for r in recs]),
        "wall_s": np.float64(wall),
        "workers": np.int64(workers),
    }
    out["env_steps_per_s"] = np.float64(out["steps_simulated"].sum() / wall) if wall > 0 else np.float64(np.nan)
    if record_points:
        pmax = int(out["n_points"].max())
        pts = np.full((N, record_points + 1, 2, pmax), np.nan)
        for i, r in enumerate(recs):
            pts[i, :, :, :r["n_points"]] = r["points"]
        out["points"] = pts
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("job", help="input .npz (bodies, env, steps, optional actions)")
    ap.add_argument("result", help="output .npz")
    ap.add_argument("--workers", type=int, default=1, help="parallel rollout processes (default 1)")
    ap.add_argument("--record-points", type=int, default=0, metavar="S",
                    help="also store all robot point positions for the first S env steps")
    args = ap.parse_args(argv)
    bodies, env, steps, actions = load_job(args.job)
    workers = max(1, min(args.workers, len(bodies)))
    out = run_job(bodies, env, steps, actions, workers, min(args.record_points, steps))
    tmp = args.result + ".tmp.npz"
    np.savez(tmp, **out)
    os.replace(tmp, args.result)
    print(f"evogym_oracle: {len(bodies)} bodies, env {env}, {int(out['steps_simulated'].sum())} env steps "
          f"in {float(out['wall_s']):.2f} s ({float(out['env_steps_per_s']):.0f} steps/s, "
          f"{workers} worker(s))", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
