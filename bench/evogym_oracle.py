"""Reference rollouts in EvoGym 2.0.0 -- the oracle the taichi_vox parity checks compare against.

Run with the Python of a venv that has ``evogym==2.0.0`` installed (this file never imports
taichi_vox, and needs only numpy, gymnasium and evogym)::

    python bench/evogym_oracle.py JOB.npz RESULT.npz [--workers K] [--record-points S]
                                  [--record-decisions K]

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
  * optional ``weights``: (N, 2401) float64 flat parameters of the research *modular* MLP
    (``parameters_to_vector`` order of Linear(73, 32), ReLU, Linear(32, 1): W1 (32, 73)
    row-major, b1 (32), W2 (1, 32), b2 (1)). The network is evaluated here in numpy from the
    robot's current points every 5 env steps (see :func:`modular_observations`); its
    multiplier clip(1 + sigmoid(out) - 0.4, 0.6, 1.6) is held for 5 env steps.
    ``actions`` and ``weights`` are mutually exclusive.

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
    NaN-padded;
  * modular controller only: ``decision_actions`` (N, D, Amax) the multipliers chosen at each
    of the D = ceil(steps / 5) decisions (NaN-padded), and with ``--record-decisions K``
    ``decision_obs`` (N, K, Amax, 73) the network inputs of the first K decisions.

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
    kind "modular": the research decentralised MLP; ``params`` is a :class:`ModularState`.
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
    if ctrl.kind == "modular":
        m: ModularState = ctrl.params
        if t % DECISION_PERIOD == 0:
            k = t // DECISION_PERIOD
            now = env.get_time()
            # BenchmarkBase rescales both to simulation units (EvoSim's /0.1, then x 0.1)
            pos = np.asarray(env.object_pos_at_time(now, "robot"), dtype=np.float64)
            vel = np.asarray(env.object_vel_at_time(now, "robot"), dtype=np.float64)
            obs = modular_observations(m.body, m.corners, pos, vel, float(k % 2))
            m.held = modular_multipliers(m.weights, obs)
            if m.held.shape != (n_actuators,):
                raise RuntimeError(f"{m.held.shape[0]} actuator rows but EvoGym has {n_actuators} actuators")
            if k < m.actions.shape[0]:
                m.actions[k] = m.held
            if k < m.obs.shape[0]:
                m.obs[k] = obs
        return m.held.copy()
    raise ValueError(f"unknown controller kind {ctrl.kind!r}")


# ----------------------------------------------------------------------------- modular MLP
# Independent numpy implementation of the research code's decentralised ("modular")
# controller, written from the spec (evogym-physics.md section 8, protocol.md "Controllers").
N_FEATURES = 8  # one-hot material (5), volume, vx, vy
N_INPUTS = 9 * N_FEATURES + 1  # 3x3 Moore block + time signal
N_HIDDEN = 32
N_PARAMS = N_INPUTS * N_HIDDEN + N_HIDDEN + N_HIDDEN + 1  # 2401
TL, TR, BL, BR = range(4)
VOXEL = 0.1


@dataclass
class ModularState:
    body: np.ndarray  # (H, W) materials
    corners: np.ndarray  # (H, W, 4) point index of TL, TR, BL, BR; -1 for empty cells
    weights: np.ndarray  # (N_PARAMS,)
    actions: np.ndarray  # (D, A) multipliers chosen at each decision (NaN until taken)
    obs: np.ndarray  # (K, A, 73) recorded inputs of the first K decisions
    held: np.ndarray | None = None


def corner_table(body: np.ndarray) -> tuple[np.ndarray, int]:
    """Point index of each cell's corners (TL, TR, BL, BR) in EvoGym's creation order.

    Cells are visited in reading order; every pair of 4-adjacent non-empty cells is connected.
    TL: the upper neighbour's BL, the left neighbour's TR, the upper-left diagonal's BR (the
    diagonal counts when reachable through the upper or the left neighbour); TR: the upper
    neighbour's BR, the upper-right diagonal's BL (reachable through the upper or the right
    neighbour); BL: the left neighbour's BR; BR: always new. Later candidates overwrite earlier
    ones (EvoGym's order); a corner without candidate becomes the next new point.
    Returns (corners (H, W, 4) with -1 for empty cells, number of points).
    """
    body = np.asarray(body)
    H, W = body.shape
    filled = body != 0
    corners = np.full((H, W, 4), -1, dtype=np.int64)
    n = 0

    def occupied(r, c):
        return 0 <= r < H and 0 <= c < W and bool(filled[r, c])

    for r in range(H):
        for c in range(W):
            if not filled[r, c]:
                continue
            up, left, right = occupied(r - 1, c), occupied(r, c - 1), occupied(r, c + 1)
            cand = {TL: [], TR: [], BL: []}
            if up:
                cand[TL].append(corners[r - 1, c, BL])
            if left:
                cand[TL].append(corners[r, c - 1, TR])
            if occupied(r - 1, c - 1) and (up or left):
                cand[TL].append(corners[r - 1, c - 1, BR])
            if up:
                cand[TR].append(corners[r - 1, c, BR])
            if occupied(r - 1, c + 1) and (up or right):
                cand[TR].append(corners[r - 1, c + 1, BL])
            if left:
                cand[BL].append(corners[r, c - 1, BR])
            for k in (TL, TR, BL):
                if cand[k]:
                    if len(set(int(v) for v in cand[k])) != 1:
                        raise RuntimeError(f"cell ({r},{c}) corner {k}: inconsistent candidates {cand[k]}")
                    corners[r, c, k] = cand[k][-1]
                else:
                    corners[r, c, k] = n
                    n += 1
            corners[r, c, BR] = n
            n += 1
    return corners, n


def check_corner_table(body: np.ndarray, corners: np.ndarray, n_points: int, pos: np.ndarray) -> None:
    """Raise unless every cell's corners sit at its geometric corners in EvoGym's reset state."""
    if pos.shape != (2, n_points):
        raise RuntimeError(f"corner table has {n_points} points, EvoGym's robot {pos.shape[1]}")
    rows, cols = np.nonzero(np.asarray(body) != 0)
    # the leftmost filled column's left side is at min x, the topmost filled row's top at max y
    x0 = pos[0].min() - cols.min() * VOXEL
    y0 = pos[1].max() + rows.min() * VOXEL
    for r, c in zip(rows, cols):
        for k, (dc, dr) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):  # TL, TR, BL, BR
            want = np.array([x0 + (c + dc) * VOXEL, y0 - (r + dr) * VOXEL])
            got = pos[:, corners[r, c, k]]
            if np.abs(got - want).max() > 1e-9:
                raise RuntimeError(f"cell ({r},{c}) corner {'TL TR BL BR'.split()[k]}: point "
                                   f"{corners[r, c, k]} at {got}, expected {want}")


def cell_features(body: np.ndarray, corners: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """(H + 2, W + 2, 8) per-cell features with a 1-cell border of padding.

    Non-empty cell: one-hot of the material code (index = code), volume = shoelace area of
    the quad (TR, TL, BL, BR) / 0.01 - 1, mean (vx, vy) of its 4 corners. Empty cells and the
    border: [1, 0, 0, 0, 0], 0, 0, 0.
    """
    H, W = body.shape
    feats = np.zeros((H + 2, W + 2, N_FEATURES), dtype=np.float64)
    feats[:, :, 0] = 1.0
    for r in range(H):
        for c in range(W):
            code = int(body[r, c])
            if code == 0:
                continue
            f = feats[r + 1, c + 1]
            f[0] = 0.0
            f[code] = 1.0
            quad = corners[r, c, [TR, TL, BL, BR]]
            x, y = pos[0, quad], pos[1, quad]
            area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))
            f[5] = area / (VOXEL * VOXEL) - 1.0
            v = vel[:, corners[r, c]]
            f[6] = (v[0, 0] + v[0, 1] + v[0, 2] + v[0, 3]) / 4.0
            f[7] = (v[1, 0] + v[1, 1] + v[1, 2] + v[1, 3]) / 4.0
    return feats


def modular_observations(body, corners, pos, vel, time_signal: float) -> np.ndarray:
    """(A, 73) network inputs, one row per actuator (codes 3, 4) in scan order."""
    feats = cell_features(body, corners, pos, vel)
    rows = []
    for r, c in zip(*np.nonzero(np.isin(body, (3, 4)))):
        block = feats[r:r + 3, c:c + 3]  # row offsets -1..1 (outer), col offsets -1..1 (inner)
        rows.append(np.concatenate([block.reshape(-1), [time_signal]]))
    return np.array(rows, dtype=np.float64).reshape(-1, N_INPUTS)


def modular_multipliers(weights: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Shared MLP on every row: multiplier clip(1 + sigmoid(out) - 0.4, 0.6, 1.6)."""
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (N_PARAMS,):
        raise ValueError(f"modular weights must have {N_PARAMS} values, got {w.shape}")
    i = 0
    w1 = w[i:i + N_HIDDEN * N_INPUTS].reshape(N_HIDDEN, N_INPUTS); i += N_HIDDEN * N_INPUTS
    b1 = w[i:i + N_HIDDEN]; i += N_HIDDEN
    w2 = w[i:i + N_HIDDEN].reshape(1, N_HIDDEN); i += N_HIDDEN
    b2 = w[i:i + 1]
    hidden = np.maximum(obs @ w1.T + b1, 0.0)
    out = (hidden @ w2.T + b2)[:, 0]
    offset = 1.0 / (1.0 + np.exp(-out)) - 0.4
    return np.clip(1.0 + offset, 0.6, 1.6)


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
    if ctrl.kind == "modular":
        m: ModularState = ctrl.params
        check_corner_table(body, m.corners, int(m.corners.max()) + 1, pos)
        vel0 = np.asarray(env.object_vel_at_time(env.get_time(), "robot"), dtype=np.float64)
        if np.any(vel0 != 0.0):
            raise RuntimeError("EvoGym's reset velocities are not zero")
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
    if ctrl.kind == "modular":
        out["decision_actions"] = ctrl.params.actions
        out["decision_obs"] = ctrl.params.obs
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
    weights = job["weights"] if "weights" in job.files else None
    if weights is not None:
        if actions is not None:
            raise ValueError("a job holds either actions or weights, not both")
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (len(bodies), N_PARAMS):
            raise ValueError(f"weights must be (N={len(bodies)}, {N_PARAMS}), got {weights.shape}")
        if not np.all(np.isfinite(weights)):
            raise ValueError("weights contain NaN or infinite values")
    return bodies, env, steps, actions, weights


def _task(args):
    i, body, env, steps, actions, weights, record_points, record_decisions = args
    if weights is not None:
        corners, _ = corner_table(body)
        n_act = int(np.isin(body, (3, 4)).sum())
        D = math.ceil(steps / DECISION_PERIOD)
        state = ModularState(
            body=np.asarray(body, dtype=np.int64), corners=corners, weights=weights,
            actions=np.full((D, n_act), np.nan), obs=np.full((min(record_decisions, D), n_act, N_INPUTS), np.nan),
        )
        ctrl = Controller("modular", params=state)
    elif actions is None:
        ctrl = Controller("fixed")
    else:
        ctrl = Controller("open_loop", actions)
    return i, rollout(body, env, steps, ctrl, record_points)


def run_job(bodies, env, steps, actions=None, workers=1, record_points=0, weights=None,
            record_decisions=0) -> dict:
    N = len(bodies)
    tasks = [(i, bodies[i], env, steps, None if actions is None else actions[i],
              None if weights is None else weights[i], record_points, record_decisions)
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
    if weights is not None:
        amax = int(out["n_actuators"].max())
        D = math.ceil(steps / DECISION_PERIOD)
        K = min(record_decisions, D)
        acts = np.full((N, D, amax), np.nan)
        obs = np.full((N, K, amax, N_INPUTS), np.nan)
        for i, r in enumerate(recs):
            a = r["decision_actions"]
            acts[i, :, :a.shape[1]] = a
            obs[i, :, :a.shape[1]] = r["decision_obs"]
        out["decision_actions"] = acts
        out["decision_obs"] = obs
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("job", help="input .npz (bodies, env, steps, optional actions or weights)")
    ap.add_argument("result", help="output .npz")
    ap.add_argument("--workers", type=int, default=1, help="parallel rollout processes (default 1)")
    ap.add_argument("--record-points", type=int, default=0, metavar="S",
                    help="also store all robot point positions for the first S env steps")
    ap.add_argument("--record-decisions", type=int, default=0, metavar="K",
                    help="modular controller: also store the network inputs of the first K decisions")
    args = ap.parse_args(argv)
    bodies, env, steps, actions, weights = load_job(args.job)
    workers = max(1, min(args.workers, len(bodies)))
    out = run_job(bodies, env, steps, actions, workers, min(args.record_points, steps), weights,
                  max(0, args.record_decisions))
    tmp = args.result + ".tmp.npz"
    np.savez(tmp, **out)
    os.replace(tmp, args.result)
    print(f"evogym_oracle: {len(bodies)} bodies, env {env}, {int(out['steps_simulated'].sum())} env steps "
          f"in {float(out['wall_s']):.2f} s ({float(out['env_steps_per_s']):.0f} steps/s, "
          f"{workers} worker(s))", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
