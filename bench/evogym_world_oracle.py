"""Reference point traces of every object in any EvoGym 2.0.0 task world -- the oracle of
``bench/parity_worlds.py``.

Run with the Python of a venv that has ``evogym==2.0.0`` installed (this file never imports
taichi_vox and needs only numpy, gymnasium and evogym)::

    python bench/evogym_world_oracle.py JOB.npz RESULT.npz [--workers K] [--timeout S] [--quiet]
    python bench/evogym_world_oracle.py --list-tasks      # EvoGym's BASELINE_ENV_NAMES as JSON

Each job row is one rollout, recorded in its own child process (EvoGym's simulator can crash a
long-lived process that has built many environments): at most K children at a time, each
killed after S seconds. A crash (the child dies on a signal), a timeout or a Python exception is
reported in the row's ``status`` and ``message``; it never stops the other rows.

What one rollout does, exactly as EvoGym builds and steps the world:
  * ``random.seed(seed)`` (Python's ``random``; Catcher-v0 draws the package/peg offsets from it
    and BidirectionalWalker-v0 its goals, nothing else draws), then
    ``gymnasium.make(task, body=body, connections=connections)`` and ``reset(seed=seed)``.
    Catcher-v0 draws ``offsetx = randint(-6, 4)``, ``offsety = randint(0, 5)`` in the
    constructor and again in ``reset`` (which rebuilds the world and the simulator); the
    offsets of the world actually simulated (the ``reset`` draw) are recorded.
  * every env step: ``EvoGymBase.step(env, {"robot": a})`` -- the physics only: clip to
    [0.6, 1.6], ``sim.set_action``, ``sim.step()`` -- bypassing the task's reward, observation
    and termination. The rollout stops at the first step where ``sim.step()`` returns True
    (unstable); that step's row holds what EvoGym then reports, the previous snapshot (an
    unstable step writes no snapshot and does not advance the time).
  * positions come from the C++ ``Sim.object_pos_at_time`` (simulation units, 0.1 per voxel, as
    the simulator holds them). ``EvoSim.object_pos_at_time`` divides these by 0.1 (voxel units)
    and ``BenchmarkBase.object_pos_at_time`` multiplies that by 0.1 again (simulation units, not
    always bit-identical); ``env_unit_diff`` records how far the env's values are from the raw
    ones.

JOB.npz (plain arrays only, no pickles: the two sides run different numpy versions)
  * ``tasks`` (N,) str: gymnasium ids such as "Carrier-v0";
  * ``bodies`` (N, Hmax, Wmax) int with ``body_shapes`` (N, 2): body i is the top-left
    ``h x w`` block (row 0 is the top, EvoGym's matrix convention);
  * ``steps`` (N,) int: env steps per rollout;
  * ``actions`` (N, Smax, Amax) float: target length multipliers per env step in actuator scan
    order (only the first n_actuators columns and the first steps rows are used);
  * ``seeds`` (N,) int: Python ``random`` seed and ``reset`` seed;
  * optional ``conn_counts`` (N,) int (-1: None, EvoGym's full connectivity; k >= 0: k
    connections) and ``connections`` (2, sum k) int: row i's (2, k) block in row order (EvoGym's
    format: indices into the flattened body);
  * optional ``labels`` (N,) str;
  * optional ``perturb_dx`` (N,) float and ``perturb_step`` (N,) int (the chaos check of
    ``parity_worlds.py --chaos-check``): right after env step ``perturb_step`` (0: right after
    ``reset``; -1 or ``perturb_dx`` 0: no perturbation) every *movable* object (one without a fixed
    voxel, the robot included) is moved by ``perturb_dx`` in x with the simulator's own
    ``Sim.translate_object`` (C++ ``Environment::translate_object``: adds to ``points_pos`` only,
    not ``pos_last``, then re-saves the snapshot of that step, so the recorded row of step
    ``perturb_step`` is the perturbed state). A shift below half an ulp of a coordinate (|x| >= 16
    for 1e-15) leaves that coordinate unchanged; ``perturb_moved`` counts what really moved.

RESULT.npz, per row i
  * ``status`` (N,) str: "ok", "error" (Python exception, e.g. the body overlaps the terrain),
    "crash" (child killed by a signal / died without a result), "timeout"; ``message`` (N,) str;
    ``exitcode`` (N,) int;
  * ``steps_simulated`` (N,) int (the unstable step counted), ``unstable`` (N,) bool,
    ``unstable_step`` (N,) int (-1 if stable), ``n_actuators`` (N,) int, ``row_wall_s`` (N,);
  * ``offsets`` (N, 2) int: Catcher-v0's (offsetx, offsety) of the simulated world (0, 0 for
    other tasks); ``has_offsets`` (N,) bool;
  * ``env_unit_diff`` (N,): max |BenchmarkBase.object_pos_at_time - raw C++ positions|;
  * ``object_names_{i}`` (n_obj,) str in EvoGym's creation order (EvoSim adds objects with an
    actuator first, then the others, each group sorted by name: "block_10" before "block_2");
  * ``object_n_points_{i}`` (n_obj,) int; ``object_cells_{i}`` (n_obj, 4) int: the object's
    bounding-box placement (x, y of its bottom-left cell, width, height) in world cells;
  * ``points_{i}`` (steps_i + 1, sum n_points, 2) float64: every point of every object, objects
    concatenated in creation order (this equals ``Sim.pos_at_time``; checked), at reset and after
    every env step; NaN after the rollout ended;
  * ``goals_{i}`` int: BidirectionalWalker-v0's goal x positions (voxels), else empty;
  * ``perturb_applied`` (N,) bool (False also when the rollout ended before ``perturb_step``),
    ``perturb_moved`` (N,) int: points whose position changed, ``perturb_movable`` (N,) int: points
    of the movable objects, ``perturb_objects_{i}`` str: the objects moved;
  * scalars: ``wall_s`` (whole job), ``workers``, ``timeout_s``, ``evogym_version``.
"""
from __future__ import annotations

import argparse
import json
import random
import sys

import numpy as np

import evogym_runner as runner

ACTION_LO, ACTION_HI = 0.6, 1.6


# ----------------------------------------------------------------------------- one rollout
def creation_order(world) -> list[str]:
    """Object names in the order EvoSim adds them to the simulator.

    EvoSim._init_world_items sorts (0, name) for objects holding an actuator (robots) and
    (1, name) for the others, then adds them in that order."""
    keyed = []
    for name, obj in world.objects.items():
        grid = np.asarray(obj.grid)
        keyed.append((0 if np.isin(grid, (3, 4)).any() else 1, name))
    return [name for _, name in sorted(keyed)]


def movable_objects(world, names: list[str]) -> list[str]:
    """Objects without a fixed voxel (material 5), in creation order: the ones a position
    perturbation may move (moving a fixed voxel would change the terrain, not the state)."""
    return [n for n in names if not (np.asarray(world.objects[n].grid) == 5).any()]


def rollout(task: str, body: np.ndarray, connections, steps: int, actions: np.ndarray, seed: int,
            perturb_dx: float = 0.0, perturb_step: int = -1) -> dict:
    import gymnasium
    import evogym.envs  # noqa: F401  (registers the tasks)
    from evogym.envs.base import EvoGymBase
    from evogym.simulator_cpp import Sim

    random.seed(seed)
    wrapped = gymnasium.make(task, body=body, connections=connections)
    wrapped.reset(seed=seed)
    env = wrapped.unwrapped
    sim = env.sim  # Catcher-v0's reset builds a new one: read it after reset
    names = creation_order(env.world)
    if set(names) != set(sim._object_names):
        raise RuntimeError(f"world objects {sorted(names)} != simulator objects {sorted(sim._object_names)}")
    n_act = int(env.get_dim_action_space("robot"))
    if actions.shape[1] < n_act:
        raise ValueError(f"{task}: the robot has {n_act} actuators, the job gives {actions.shape[1]} columns")

    def raw_points(t):
        per = [np.asarray(Sim.object_pos_at_time(sim, t, n), dtype=np.float64) for n in names]
        return per

    t0 = sim.get_time()
    per = raw_points(t0)
    n_points = [p.shape[1] for p in per]
    allp = np.asarray(Sim.pos_at_time(sim, t0), dtype=np.float64)
    cat = np.concatenate(per, axis=1)
    if not np.array_equal(allp, cat):
        raise RuntimeError("Sim.pos_at_time is not the objects' points concatenated in creation order")
    total = int(sum(n_points))
    pts = np.full((steps + 1, total, 2), np.nan)
    pts[0] = cat.T
    env_diff = 0.0

    def env_unit_diff(t, cat_raw):
        env_vals = np.concatenate([np.asarray(env.object_pos_at_time(t, n), dtype=np.float64) for n in names],
                                  axis=1)
        return float(np.abs(env_vals - cat_raw).max())

    env_diff = max(env_diff, env_unit_diff(t0, cat))
    unstable_step = -1
    n = 0
    moved_objects = movable_objects(env.world, names) if perturb_dx != 0.0 and perturb_step >= 0 else []
    perturb = dict(perturb_applied=False, perturb_moved=0, perturb_movable=0,
                   perturb_objects=np.array(moved_objects))

    def apply_perturbation(row: int) -> None:
        now = sim.get_time()
        before = np.asarray(Sim.pos_at_time(sim, now), dtype=np.float64).copy()
        for name in moved_objects:
            Sim.translate_object(sim, float(perturb_dx), 0.0, name)  # re-saves the snapshot at `now`
        if sim.get_time() != now:
            raise RuntimeError("translate_object moved the time")
        cat_p = np.concatenate(raw_points(now), axis=1)
        pts[row] = cat_p.T
        changed = (cat_p != before).any(axis=0)
        movable = np.zeros(changed.shape, dtype=bool)
        off = 0
        for name, k in zip(names, n_points):
            if name in moved_objects:
                movable[off:off + k] = True
            off += k
        if changed[~movable].any():
            raise RuntimeError("translate_object moved points of an object it was not given")
        perturb.update(perturb_applied=True, perturb_moved=int(changed.sum()), perturb_movable=int(movable.sum()))

    if moved_objects and perturb_step == 0:
        apply_perturbation(0)
    for t in range(steps):
        a = np.array(actions[t, :n_act], dtype=np.float64)
        time_before = sim.get_time()
        done = bool(EvoGymBase.step(env, {"robot": a}))
        n = t + 1
        now = sim.get_time()
        if done:
            if now != time_before:
                raise RuntimeError(f"unstable step {n} advanced the time {time_before} -> {now}")
        elif now != time_before + 1:
            raise RuntimeError(f"step {n} moved the time {time_before} -> {now}")
        cat = np.concatenate(raw_points(now), axis=1)
        pts[n] = cat.T
        env_diff = max(env_diff, env_unit_diff(now, cat))
        if done:
            unstable_step = n
            break
        if moved_objects and n == perturb_step:
            apply_perturbation(n)

    cells = []
    for name in names:
        obj = env.world.objects[name]
        cells.append([obj.pos.x, obj.pos.y, obj.grid_size.x, obj.grid_size.y])
    has_off = hasattr(env, "offsetx") and hasattr(env, "offsety")
    goals = [int(g.x_goal) for g in getattr(env, "goals", [])]
    wrapped.close()
    return dict(
        steps_simulated=n, unstable=unstable_step >= 0, unstable_step=unstable_step, n_actuators=n_act,
        object_names=np.array(names), object_n_points=np.array(n_points, dtype=np.int64),
        object_cells=np.array(cells, dtype=np.int64).reshape(-1, 4), points=pts,
        offsets=np.array([env.offsetx, env.offsety] if has_off else [0, 0], dtype=np.int64),
        has_offsets=has_off, goals=np.array(goals, dtype=np.int64), env_unit_diff=env_diff, **perturb,
    )


def _rollout_row(row: dict) -> dict:
    return rollout(row["task"], row["body"], row["connections"], row["steps"], row["actions"], row["seed"],
                   row["perturb_dx"], row["perturb_step"])


# ----------------------------------------------------------------------------- job I/O
def load_job(path: str) -> list[dict]:
    return runner.load_job(path, perturb_dx=(float, 0.0), perturb_step=(int, -1))


def _describe_ok(rec: dict) -> str:
    if bool(rec["unstable"]):
        return f"{int(rec['steps_simulated'])} steps, unstable at {int(rec['unstable_step'])}"
    return f"{int(rec['steps_simulated'])} steps"


def run_job(rows: list[dict], workers: int, timeout: float, quiet: bool = False) -> dict:
    recs, wall = runner.run_rows(rows, _rollout_row, workers, timeout, tag="oracle", label_width=10,
                                 describe_ok=_describe_ok, quiet=quiet, tmp_prefix="evogym_world_oracle_")
    N = len(rows)

    def col(key, default, dtype):
        return np.array([r.get(key, default) for r in recs], dtype=dtype)

    out = runner.result_columns(recs, wall, workers, timeout)
    out.update(
        steps_simulated=col("steps_simulated", 0, np.int64), unstable=col("unstable", False, bool),
        unstable_step=col("unstable_step", -1, np.int64), n_actuators=col("n_actuators", -1, np.int64),
        env_unit_diff=col("env_unit_diff", np.nan, np.float64), has_offsets=col("has_offsets", False, bool),
        perturb_applied=col("perturb_applied", False, bool), perturb_moved=col("perturb_moved", 0, np.int64),
        perturb_movable=col("perturb_movable", 0, np.int64),
        offsets=np.array([r["offsets"] if "offsets" in r else [0, 0] for r in recs], dtype=np.int64).reshape(N, 2),
    )
    runner.add_per_row(out, recs, ("object_names", "object_n_points", "object_cells", "points", "goals",
                                   "perturb_objects"))
    return out


def list_tasks() -> list[str]:
    from evogym.utils import BASELINE_ENV_NAMES
    return list(BASELINE_ENV_NAMES)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    runner.add_job_arguments(ap, optional=True)
    ap.add_argument("--list-tasks", action="store_true", help="print EvoGym's BASELINE_ENV_NAMES as JSON and exit")
    args = ap.parse_args(argv)
    if args.list_tasks:
        print(json.dumps(list_tasks()))
        return 0
    if not args.job or not args.result:
        ap.error("JOB and RESULT are required (or --list-tasks)")
    rows = load_job(args.job)
    workers = max(1, min(args.workers, len(rows)))
    out = run_job(rows, workers, args.timeout, args.quiet)
    runner.write_result(args.result, out)
    counts = runner.status_counts(out["status"])
    print(f"evogym_world_oracle: {len(rows)} rollouts, {int(out['steps_simulated'].sum())} env steps in "
          f"{float(out['wall_s']):.1f} s with {workers} worker(s); "
          + ", ".join(f"{k} {v}" for k, v in counts.items()), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
