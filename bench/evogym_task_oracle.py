"""Reference rollouts of EvoGym 2.0.0's tasks through gymnasium: observations, rewards, flags and
the full simulated state at every snapshot, so that re-implemented task functions can be
checked on EvoGym's own state (``tests/envs/test_tasks_*.py`` replay the result).

Run with the Python of a venv that has ``evogym==2.0.0`` (this file never imports taichi_vox and
needs only numpy, gymnasium and evogym)::

    python bench/evogym_task_oracle.py JOB.npz RESULT.npz [--workers K] [--timeout S] [--quiet]
        [--keep-going]

Each job row is one rollout, run in its own child process (EvoGym's simulator can crash a
long-lived process): at most K children at a time, each killed after S seconds. A Python
exception, a crash (the child dies on a signal) or a timeout is reported in that row's
``status`` / ``message`` and never stops the other rows.

One rollout, exactly as a gymnasium user runs EvoGym:
  * ``random.seed(seed)`` (Python's global ``random``: Catcher-v0 draws its package/peg offsets
    from it in the constructor and again in ``reset``; BidirectionalWalker-v0 draws its goals in
    the constructor and again in ``reset``; no other task draws), then
    ``gymnasium.make(task, body=body, connections=connections)`` (the registered wrappers:
    TimeLimit at the task's ``max_episode_steps``, OrderEnforcing, the passive checker) and
    ``reset(seed=seed)``;
  * then ``env.step(a)`` for each row of the job's actions, stopping after the first step that
    reports ``terminated`` or ``truncated`` (unless ``--keep-going``).

JOB.npz (plain arrays, no pickles; the same format as ``bench/evogym_world_oracle.py``)
  * ``tasks`` (N,) str gymnasium ids; ``bodies`` (N, Hmax, Wmax) int with ``body_shapes`` (N, 2):
    body i is the top-left ``h x w`` block (row 0 = top, EvoGym's matrix convention);
  * ``steps`` (N,) int; ``actions`` (N, Smax, Amax) float (first n_actuators columns used, in
    EvoGym's actuator order; EvoGym clips to [0.6, 1.6] itself);
  * ``seeds`` (N,) int (optional, default 0): the ``random.seed`` and the ``reset`` seed;
  * optional ``conn_counts`` (N,) int (-1: None = full connectivity) and ``connections``
    (2, sum k) int (row i's block, EvoGym's format); optional ``labels`` (N,) str.
  ``write_job(path, rows)`` builds one from a list of dicts (task, body, steps, actions, ...).

RESULT.npz, per row i (T = steps recorded, snapshot 0 = after reset)
  * ``status`` (N,) str "ok" / "error" / "crash" / "timeout", ``message`` (N,) str, ``exitcode``;
  * ``steps_done`` (N,) int (T), ``n_actuators`` (N,), ``obs_dim`` (N,) (EvoGym's declared
    ``observation_space.shape[0]``), ``max_episode_steps`` (N,), ``row_wall_s`` (N,);
  * ``obs_{i}`` (T+1, obs_dim) float64: the reset observation, then each step's;
  * ``reward_{i}`` (T,) float64, ``terminated_{i}`` / ``truncated_{i}`` (T,) bool;
  * ``time_{i}`` (T+1,) int: ``get_time()`` after reset and after each step;
    ``unstable_{i}`` (T,) bool: the step did not advance the time (EvoGym's sim.step() returned
    True: the simulator keeps its last snapshot, so the step's "after" state is its "before");
  * ``object_names_{i}`` (n_obj,) str, every object of the world in EvoGym's simulator order;
    ``object_n_points_{i}`` (n_obj,) int;
  * ``pos_{i}`` / ``vel_{i}`` (T+1, sum n_points, 2) float64: every point of every object
    (objects concatenated in ``object_names`` order) in SIMULATION units (0.1 per voxel) at
    ``t = time_{i}[k]``, as the simulator holds them: the C++ ``Sim.object_pos_at_time`` /
    ``object_vel_at_time`` (what ``Environment::object_orientation_at_time`` reads, and what
    taichi_vox's kernel holds). The tasks' Python code reads ``env.object_pos_at_time``
    (BenchmarkBase: EvoSim's voxel units, raw / 0.1, times 0.1), which can differ in the last
    bit: ``env_unit_diff`` (N,) is the largest such difference (positions and velocities);
  * ``orientation_{i}`` (T+1,) float64: ``env.object_orientation_at_time(t, "robot")``;
  * ``offsets_{i}`` (2,) int: Catcher-v0's (offsetx, offsety) of the simulated world (the draw
    of ``reset``), empty for other tasks;
  * ``goals_{i}`` (n_goals,) int: BidirectionalWalker-v0's goal x positions (voxels) drawn by
    ``reset``; ``current_goal_{i}`` (T+1,) int: its goal index after reset / each step (empty
    arrays for other tasks);
  * scalars ``wall_s``, ``workers``, ``timeout_s``, ``evogym_version``.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import random
import signal
import sys
import tempfile
import time
import traceback

import numpy as np


# ----------------------------------------------------------------------------- one rollout
def rollout(task: str, body: np.ndarray, connections, steps: int, actions: np.ndarray, seed: int,
            keep_going: bool = False) -> dict:
    import gymnasium
    import evogym.envs  # noqa: F401  (registers the tasks)
    from evogym.simulator_cpp import Sim

    random.seed(seed)
    wrapped = gymnasium.make(task, body=body, connections=connections)
    obs0, _ = wrapped.reset(seed=seed)
    env = wrapped.unwrapped
    sim = env.sim  # Catcher-v0's reset builds a new simulator: read it after reset
    names = [str(n) for n in sim._object_names] if hasattr(sim, "_object_names") else None
    if names is None:
        raise RuntimeError("EvoSim has no _object_names")
    n_act = int(env.get_dim_action_space("robot"))
    if actions.shape[1] < n_act:
        raise ValueError(f"{task}: the robot has {n_act} actuators, the job gives {actions.shape[1]} columns")
    obs_dim = int(env.observation_space.shape[0])
    spec = getattr(wrapped, "spec", None)
    max_steps = int(spec.max_episode_steps) if spec is not None and spec.max_episode_steps else -1

    env_diff = [0.0]

    def state(t):
        t = int(t)
        # the simulator's own values (C++ Sim, simulation units); the env's (EvoSim / 0.1, then
        # BenchmarkBase * 0.1) can differ from them in the last bit
        pos = np.concatenate([np.asarray(Sim.object_pos_at_time(sim, t, n), dtype=np.float64) for n in names], axis=1)
        vel = np.concatenate([np.asarray(Sim.object_vel_at_time(sim, t, n), dtype=np.float64) for n in names], axis=1)
        env_pos = np.concatenate([np.asarray(env.object_pos_at_time(t, n), dtype=np.float64) for n in names], axis=1)
        env_vel = np.concatenate([np.asarray(env.object_vel_at_time(t, n), dtype=np.float64) for n in names], axis=1)
        env_diff[0] = max(env_diff[0], float(np.abs(env_pos - pos).max()), float(np.abs(env_vel - vel).max()))
        return pos.T, vel.T, float(env.object_orientation_at_time(t, "robot"))

    n_points = [int(np.asarray(env.object_pos_at_time(env.get_time(), n)).shape[1]) for n in names]
    P = sum(n_points)
    obs = np.full((steps + 1, obs_dim), np.nan)
    pos = np.full((steps + 1, P, 2), np.nan)
    vel = np.full((steps + 1, P, 2), np.nan)
    ort = np.full(steps + 1, np.nan)
    times = np.full(steps + 1, -1, dtype=np.int64)
    rew = np.zeros(steps)
    term = np.zeros(steps, dtype=bool)
    trunc = np.zeros(steps, dtype=bool)
    unstable = np.zeros(steps, dtype=bool)
    goal_idx = np.full(steps + 1, -1, dtype=np.int64)
    has_goals = hasattr(env, "goals")

    obs[0] = np.asarray(obs0, dtype=np.float64)
    times[0] = int(env.get_time())
    pos[0], vel[0], ort[0] = state(times[0])
    if has_goals:
        goal_idx[0] = env.current_goal
    T = 0
    for k in range(steps):
        t_before = env.get_time()
        o, r, te, tr, _ = wrapped.step(np.array(actions[k, :n_act], dtype=np.float64))
        T = k + 1
        t_now = env.get_time()
        obs[T] = np.asarray(o, dtype=np.float64)
        rew[k], term[k], trunc[k] = float(r), bool(te), bool(tr)
        unstable[k] = t_now == t_before
        times[T] = t_now
        pos[T], vel[T], ort[T] = state(t_now)
        if has_goals:
            goal_idx[T] = env.current_goal
        if (te or tr) and not keep_going:
            break
    offsets = np.array([env.offsetx, env.offsety], dtype=np.int64) if hasattr(env, "offsetx") \
        else np.zeros(0, dtype=np.int64)
    goals = np.array([int(g.x_goal) for g in env.goals], dtype=np.int64) if has_goals else np.zeros(0, np.int64)
    wrapped.close()
    return dict(
        steps_done=T, n_actuators=n_act, env_unit_diff=env_diff[0], obs_dim=obs_dim, max_episode_steps=max_steps,
        obs=obs[:T + 1], reward=rew[:T], terminated=term[:T], truncated=trunc[:T], unstable=unstable[:T],
        time=times[:T + 1], object_names=np.array(names), object_n_points=np.array(n_points, dtype=np.int64),
        pos=pos[:T + 1], vel=vel[:T + 1], orientation=ort[:T + 1], offsets=offsets, goals=goals,
        current_goal=goal_idx[:T + 1] if has_goals else np.zeros(0, np.int64),
    )


PER_ROW = ("obs", "reward", "terminated", "truncated", "unstable", "time", "object_names", "object_n_points",
           "pos", "vel", "orientation", "offsets", "goals", "current_goal")
SCALARS = ("steps_done", "n_actuators", "obs_dim", "max_episode_steps")


def _child(row: dict, out_path: str, log_path: str, keep_going: bool) -> None:
    """Child process: silence stdout (EvoGym prints), log stderr, write the row's result."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(log, 2)
    t0 = time.perf_counter()
    try:
        rec = rollout(row["task"], row["body"], row["connections"], row["steps"], row["actions"], row["seed"],
                      keep_going)
        rec.update(status="ok", message="")
    except Exception as exc:  # reported per row
        rec = dict(status="error", message=f"{type(exc).__name__}: {exc}")
        traceback.print_exc()
    rec["row_wall_s"] = time.perf_counter() - t0
    tmp = out_path + ".tmp.npz"
    np.savez(tmp, **rec)
    os.replace(tmp, out_path)
    sys.stderr.flush()
    os._exit(0)  # skip interpreter teardown (EvoGym's destructors)


# ----------------------------------------------------------------------------- job I/O
def write_job(path: str, rows: list[dict]) -> None:
    """Write a JOB.npz from dicts with keys task, body (h, w), steps, actions (steps, n_act) and
    optional seed, connections ((2, k) or None), label."""
    N = len(rows)
    H = max(np.asarray(r["body"]).shape[0] for r in rows)
    W = max(np.asarray(r["body"]).shape[1] for r in rows)
    S = max(int(r["steps"]) for r in rows)
    A = max(max(np.asarray(r["actions"]).shape[1] for r in rows), 1)
    bodies = np.zeros((N, H, W), dtype=np.int64)
    actions = np.ones((N, S, A))
    conns, counts = [], []
    for i, r in enumerate(rows):
        b = np.asarray(r["body"], dtype=np.int64)
        bodies[i, :b.shape[0], :b.shape[1]] = b
        a = np.asarray(r["actions"], dtype=np.float64)
        actions[i, :a.shape[0], :a.shape[1]] = a
        c = r.get("connections")
        if c is None:
            counts.append(-1)
        else:
            c = np.asarray(c, dtype=np.int64).reshape(2, -1)
            counts.append(c.shape[1])
            conns.append(c)
    np.savez(path, tasks=np.array([r["task"] for r in rows]), bodies=bodies,
             body_shapes=np.array([np.asarray(r["body"]).shape for r in rows], dtype=np.int64),
             steps=np.array([int(r["steps"]) for r in rows], dtype=np.int64), actions=actions,
             seeds=np.array([int(r.get("seed", 0)) for r in rows], dtype=np.int64),
             labels=np.array([str(r.get("label", "")) for r in rows]),
             conn_counts=np.array(counts, dtype=np.int64),
             connections=np.concatenate(conns, axis=1) if conns else np.zeros((2, 0), dtype=np.int64))


def load_job(path: str) -> list[dict]:
    job = np.load(path, allow_pickle=False)
    tasks = [str(t) for t in job["tasks"]]
    N = len(tasks)
    bodies = np.asarray(job["bodies"])
    shapes = np.asarray(job["body_shapes"]) if "body_shapes" in job.files else np.tile(bodies.shape[1:], (N, 1))
    steps = np.broadcast_to(np.asarray(job["steps"], dtype=np.int64), (N,))
    actions = np.asarray(job["actions"], dtype=np.float64)
    seeds = np.broadcast_to(np.asarray(job["seeds"], dtype=np.int64), (N,)) if "seeds" in job.files \
        else np.zeros(N, dtype=np.int64)
    labels = [str(x) for x in job["labels"]] if "labels" in job.files else [""] * N
    if bodies.shape[0] != N or actions.shape[0] != N or shapes.shape != (N, 2) or actions.shape[1] < steps.max():
        raise ValueError(f"job rows disagree: {N} tasks, bodies {bodies.shape}, shapes {shapes.shape}, "
                         f"actions {actions.shape}, steps up to {steps.max()}")
    conns = [None] * N
    if "conn_counts" in job.files:
        counts = np.asarray(job["conn_counts"], dtype=np.int64)
        flat = np.asarray(job["connections"], dtype=np.int64).reshape(2, -1)
        off = 0
        for i, k in enumerate(counts):
            if k >= 0:
                conns[i] = flat[:, off:off + k].copy()
                off += k
        if off != flat.shape[1]:
            raise ValueError(f"conn_counts sum to {off}, connections has {flat.shape[1]} columns")
    return [dict(index=i, task=tasks[i], body=np.asarray(bodies[i, :shapes[i, 0], :shapes[i, 1]], dtype=np.int64),
                 connections=conns[i], steps=int(steps[i]), actions=actions[i, :int(steps[i])],
                 seed=int(seeds[i]), label=labels[i]) for i in range(N)]


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def run_job(rows: list[dict], workers: int, timeout: float, quiet: bool = False, keep_going: bool = False) -> dict:
    import gymnasium  # noqa: F401  (imported before forking: children start warm)
    import evogym.envs  # noqa: F401

    ctx = mp.get_context("fork")
    N = len(rows)
    recs: list[dict | None] = [None] * N
    pending, running = list(range(N)), {}
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="evogym_task_oracle_") as tmp:
        while pending or running:
            while pending and len(running) < workers:
                i = pending.pop(0)
                out, log = os.path.join(tmp, f"row{i}.npz"), os.path.join(tmp, f"row{i}.log")
                p = ctx.Process(target=_child, args=(rows[i], out, log, keep_going), daemon=True)
                p.start()
                running[i] = (p, time.perf_counter(), out, log)
            time.sleep(0.01)
            for i in list(running):
                p, t0, out, log = running[i]
                elapsed = time.perf_counter() - t0
                if p.is_alive() and elapsed <= timeout:
                    continue
                if p.is_alive():
                    p.kill()
                    p.join()
                    rec = dict(status="timeout", message=f"killed after {timeout:g} s", row_wall_s=elapsed)
                else:
                    p.join()
                    if os.path.exists(out):
                        with np.load(out, allow_pickle=False) as z:
                            rec = {k: z[k] for k in z.files}
                        rec["status"], rec["message"] = str(rec["status"]), str(rec["message"])
                    else:
                        why = _signal_name(p.exitcode) if p.exitcode < 0 else f"exit code {p.exitcode}"
                        tail = ""
                        if os.path.exists(log):
                            with open(log, errors="replace") as f:
                                tail = " | ".join(f.read().strip().splitlines()[-3:])
                        rec = dict(status="crash", message=f"child died ({why}) without a result"
                                   + (f"; stderr: {tail}" if tail else ""), row_wall_s=elapsed)
                rec["exitcode"] = p.exitcode if p.exitcode is not None else -9
                recs[i] = rec
                del running[i]
                if not quiet or rec["status"] != "ok":
                    r = rows[i]
                    extra = f"{int(rec['steps_done'])} steps" if rec["status"] == "ok" else rec["message"]
                    print(f"[task-oracle] row {i:3d} {r['task']:22s} {r['label']:12s} {rec['status']:7s} "
                          f"{float(rec['row_wall_s']):6.2f} s  {extra}", file=sys.stderr, flush=True)
    out = dict(
        status=np.array([r["status"] for r in recs]), message=np.array([r["message"] for r in recs]),
        exitcode=np.array([int(r["exitcode"]) for r in recs], dtype=np.int64),
        row_wall_s=np.array([float(r["row_wall_s"]) for r in recs]),
        tasks=np.array([r["task"] for r in rows]), labels=np.array([r["label"] for r in rows]),
        seeds=np.array([r["seed"] for r in rows], dtype=np.int64),
        wall_s=np.float64(time.perf_counter() - t_start), workers=np.int64(workers), timeout_s=np.float64(timeout),
    )
    for key in SCALARS:
        out[key] = np.array([int(r.get(key, -1)) for r in recs], dtype=np.int64)
    out["env_unit_diff"] = np.array([float(r.get("env_unit_diff", np.nan)) for r in recs])
    try:
        import importlib.metadata as md
        out["evogym_version"] = np.array(md.version("evogym"))
    except Exception:
        out["evogym_version"] = np.array("unknown")
    for i, r in enumerate(recs):
        if r["status"] == "ok":
            for key in PER_ROW:
                out[f"{key}_{i}"] = r[key]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("job", help="input .npz (tasks, bodies, body_shapes, steps, actions, seeds, ...)")
    ap.add_argument("result", help="output .npz")
    ap.add_argument("--workers", type=int, default=1, help="child processes at a time (default 1)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per rollout (default 120)")
    ap.add_argument("--quiet", action="store_true", help="report only rows that did not finish ok")
    ap.add_argument("--keep-going", action="store_true",
                    help="keep stepping after terminated/truncated (default: stop at the first)")
    args = ap.parse_args(argv)
    rows = load_job(args.job)
    out = run_job(rows, max(1, min(args.workers, len(rows))), args.timeout, args.quiet, args.keep_going)
    tmp = args.result + ".tmp.npz"
    np.savez_compressed(tmp, **out)
    os.replace(tmp, args.result)
    st = out["status"]
    print(f"[task-oracle] {len(rows)} rows: " + ", ".join(f"{s} {int((st == s).sum())}"
          for s in ("ok", "error", "crash", "timeout")) + f"; {float(out['wall_s']):.1f} s", file=sys.stderr)
    return 0 if (st == "ok").all() else 1


if __name__ == "__main__":
    sys.exit(main())
