"""Closed-loop champion rollouts in EvoGym 2.0.0 through its own gymnasium envs: each row a body,
a controller (the fixed 0.6 / 1.6 alternation, or the research modular MLP evaluated here in numpy
from EvoGym's robot points) and an episode length, scored as a gymnasium user scores it.

Run with the Python of a venv that has ``evogym==2.0.0`` (this file never imports taichi_vox)::

    python bench/evogym_champion_oracle.py JOB.npz RESULT.npz [--workers K] [--timeout S] [--quiet]

``bench/rescore_champions.py`` writes the job and reads the result. Each row runs in its own child
process (``evogym_runner``: EvoGym's simulator can crash a long-lived process), at most K at a
time, each killed after S seconds; an exception, a crash or a timeout is that row's ``status``.

One rollout: ``gymnasium.make(task, body=body)`` (the registered wrappers, TimeLimit at the
task's episode limit), ``reset(seed=seed)``, then one ``env.step`` per env step with the
controller's multipliers (``evogym_oracle.compute_action``: the same code that checks the
modular network's parity on the paper's worlds), until ``terminated`` or ``truncated`` or the
row's ``steps``. The score:

* a task (``fitness_kind`` "return"): the episode return, the sum of the env's rewards;
* the paper's worlds (``fitness_kind`` "paper"): ``evogym_oracle.rollout``, the paper's fitness
  R (return - 0.05 per decision + 5, the episode ending at the goal or at an unstable step).

JOB.npz (``write_champion_job``): ``evogym_runner``'s format (``tasks``, ``bodies``, ``body_shapes``, ``steps``, ``seeds``,
``labels``; its ``actions`` are unused) plus ``controllers`` (N,) str "fixed" / "modular",
``weights`` (N, 2401) float64 (rows of fixed controllers ignored) and ``fitness_kind`` (N,) str.

RESULT.npz: ``evogym_runner``'s columns (``status``, ``message``, ``row_wall_s``, ...) and per row
``fitness``, ``episode_return``, ``steps_done`` (NaN / -1 where the row did not finish ok).
"""
from __future__ import annotations

import contextlib
import io
import math
import sys

import numpy as np

import evogym_oracle as oracle
import evogym_runner as runner

CONTROLLERS = ("fixed", "modular")
FITNESS_KINDS = ("return", "paper")


def _controller(kind: str, body: np.ndarray, weights: np.ndarray, steps: int) -> oracle.Controller:
    if kind == "fixed":
        return oracle.Controller("fixed")
    if kind != "modular":
        raise ValueError(f"controller {kind!r}: this oracle runs {', '.join(CONTROLLERS)}")
    corners, _ = oracle.corner_table(body)
    n_act = int(np.isin(body, (3, 4)).sum())
    state = oracle.ModularState(body=np.asarray(body, dtype=np.int64), corners=corners,
                                weights=np.asarray(weights, dtype=np.float64),
                                actions=np.full((math.ceil(steps / oracle.DECISION_PERIOD), n_act), np.nan),
                                obs=np.zeros((0, n_act, oracle.N_INPUTS)))
    return oracle.Controller("modular", params=state)


def task_rollout(task: str, body: np.ndarray, steps: int, ctrl: oracle.Controller, seed: int) -> dict:
    """A task's episode return under ``ctrl`` (at most ``steps`` env steps)."""
    import gymnasium
    import evogym.envs  # noqa: F401  (registers the tasks)

    wrapped = gymnasium.make(task, body=np.asarray(body, dtype=np.int64))
    wrapped.reset(seed=seed)
    env = wrapped.unwrapped
    n_act = int(env.get_dim_action_space("robot"))
    if ctrl.kind == "modular":
        m = ctrl.params
        pos = np.asarray(env.object_pos_at_time(env.get_time(), "robot"), dtype=np.float64)
        oracle.check_corner_table(body, m.corners, int(m.corners.max()) + 1, pos)
    total, n = 0.0, 0
    sink = io.StringIO()
    for t in range(steps):
        action = oracle.compute_action(ctrl, t, env, n_act)
        with contextlib.redirect_stdout(sink):  # EvoGym prints a warning on instability
            _obs, reward, terminated, truncated, _info = wrapped.step(action)
        total += float(reward)
        n = t + 1
        if terminated or truncated:
            break
    wrapped.close()
    return dict(episode_return=total, fitness=total, steps_done=n)


def rollout_row(row: dict) -> dict:
    body, steps, kind = row["body"], int(row["steps"]), str(row["controller"])
    ctrl = _controller(kind, body, row["weights"], steps)
    if row["fitness_kind"] == "paper":
        rec = oracle.rollout(body, row["task"], steps, ctrl)
        return dict(episode_return=float(rec["reward_sum"]), fitness=float(rec["fitness"]),
                    steps_done=int(rec["steps_simulated"]))
    if row["fitness_kind"] != "return":
        raise ValueError(f"fitness_kind {row['fitness_kind']!r}: expected one of {FITNESS_KINDS}")
    return task_rollout(row["task"], body, steps, ctrl, int(row["seed"]))


def write_champion_job(path: str, rows: list[dict]) -> None:
    """Write a JOB.npz from dicts with keys task, body, steps, controller ("fixed" / "modular"),
    weights (N_PARAMS values; ignored for fixed), fitness_kind ("return" / "paper") and optional
    seed, label."""
    weights = np.zeros((len(rows), oracle.N_PARAMS))
    for i, r in enumerate(rows):
        if r["controller"] == "modular":
            weights[i] = np.asarray(r["weights"], dtype=np.float64).reshape(-1)
    # the runner's actions (all 1.0, one column) go unused: these rows drive themselves
    runner.write_job(path, [dict(task=r["task"], body=r["body"], steps=r["steps"], actions=np.ones((1, 1)),
                                 seed=r.get("seed", 0), label=r.get("label", "")) for r in rows],
                     controllers=np.array([str(r["controller"]) for r in rows]), weights=weights,
                     fitness_kind=np.array([str(r["fitness_kind"]) for r in rows]))


def load_rows(path: str) -> list[dict]:
    rows = runner.load_job(path)
    job = np.load(path, allow_pickle=False)
    controllers = [str(c) for c in job["controllers"]]
    kinds = [str(k) for k in job["fitness_kind"]]
    weights = np.asarray(job["weights"], dtype=np.float64)
    if len(controllers) != len(rows) or len(kinds) != len(rows) or weights.shape != (len(rows), oracle.N_PARAMS):
        raise ValueError(f"job rows disagree: {len(rows)} rows, {len(controllers)} controllers, "
                         f"{len(kinds)} fitness kinds, weights {weights.shape} (want ({len(rows)}, {oracle.N_PARAMS}))")
    for row, c, k, w in zip(rows, controllers, kinds, weights):
        row.update(controller=c, fitness_kind=k, weights=w)
    return rows


def run_job(rows: list[dict], workers: int, timeout: float, quiet: bool = False) -> dict:
    recs, wall = runner.run_rows(
        rows, rollout_row, workers, timeout, tag="champion-oracle", label_width=28,
        describe_ok=lambda rec: f"fitness {float(rec['fitness']):.4f} in {int(rec['steps_done'])} steps",
        quiet=quiet, tmp_prefix="evogym_champion_oracle_")
    out = runner.result_columns(recs, wall, workers, timeout)
    ok = [r["status"] == "ok" for r in recs]
    out["fitness"] = np.array([float(r["fitness"]) if k else np.nan for r, k in zip(recs, ok)])
    out["episode_return"] = np.array([float(r["episode_return"]) if k else np.nan for r, k in zip(recs, ok)])
    out["steps_done"] = np.array([int(r["steps_done"]) if k else -1 for r, k in zip(recs, ok)], dtype=np.int64)
    return out


def main(argv=None) -> int:
    return runner.oracle_main(argv, __doc__, "champion-oracle", load_rows, run_job)


if __name__ == "__main__":
    sys.exit(main())
