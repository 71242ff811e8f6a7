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

import random
import sys

import numpy as np

import evogym_runner as runner
from evogym_runner import load_job, write_job  # noqa: F401  (write_job: parity_tasks.py, tests import it)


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


def _rollout_row(row: dict, keep_going: bool) -> dict:
    return rollout(row["task"], row["body"], row["connections"], row["steps"], row["actions"], row["seed"],
                   keep_going)


def run_job(rows: list[dict], workers: int, timeout: float, quiet: bool = False, keep_going: bool = False) -> dict:
    recs, wall = runner.run_rows(
        rows, lambda row: _rollout_row(row, keep_going), workers, timeout, tag="task-oracle", label_width=12,
        describe_ok=lambda rec: f"{int(rec['steps_done'])} steps", quiet=quiet, tmp_prefix="evogym_task_oracle_")
    out = runner.result_columns(recs, wall, workers, timeout)
    out.update(tasks=np.array([r["task"] for r in rows]), labels=np.array([r["label"] for r in rows]),
               seeds=np.array([r["seed"] for r in rows], dtype=np.int64))
    for key in SCALARS:
        out[key] = np.array([int(r.get(key, -1)) for r in recs], dtype=np.int64)
    out["env_unit_diff"] = np.array([float(r.get("env_unit_diff", np.nan)) for r in recs])
    runner.add_per_row(out, recs, PER_ROW)
    return out


def main(argv=None) -> int:
    def keep_going_argument(ap):
        ap.add_argument("--keep-going", action="store_true",
                        help="keep stepping after terminated/truncated (default: stop at the first)")

    return runner.oracle_main(argv, __doc__, "task-oracle", load_job, run_job, keep_going_argument,
                              lambda args: {"keep_going": args.keep_going})


if __name__ == "__main__":
    sys.exit(main())
