"""Replay EvoGym 2.0.0's recorded rollouts through the manipulation and shape tasks.

The data (tests/data/evogym_tasks/manip_*.npz, shape_*.npz; made by manip_record.py there with
bench/evogym_task_oracle.py) holds, per task, two bodies x 30 steps: the robot's and the task
object's points at every snapshot and EvoGym's observations, rewards and flags. Each step is
replayed for both bodies at once (N = 2, the smaller body NaN-padded), with the StepView built
as base.py documents (before = the step's start, after = its end, initial = the reset state).

Tolerances: observations and rewards to 1e-9, termination exactly. The positions are the
simulator's own (the oracle's C++ Sim values): on them even the object orientation entry matches
EvoGym to ~1e-17, although EvoGym's estimate is discontinuous (clamps and a reflection test), so
states differing by rounding can give orientations 4.5e-3 or ~2 pi apart.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from reference.tasks import MANIPULATION_TASKS, Snapshot, StepView
from reference.tasks.shape import SHAPE_TASKS, convex_hull_area
from taichi_vox.envs.tasks.manipulation import biwalk_init_state, catcher_init_state, catcher_offsets

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "evogym_tasks")
TOL = 1e-9
ORT_TOL = 1e-9
ORT_COLUMN = {"Catcher-v0": 6, "BeamToppler-v0": 6, "BeamSlider-v0": 6, "Lifter-v0": 6}
MANIP_IDS = ("Carrier-v0", "Carrier-v1", "Pusher-v0", "Pusher-v1", "Thrower-v0", "Catcher-v0",
             "BeamToppler-v0", "BeamSlider-v0", "Lifter-v0", "BidirectionalWalker-v0")
SHAPE_IDS = ("AreaMaximizer-v0", "AreaMinimizer-v0", "WingspanMazimizer-v0", "HeightMaximizer-v0")


def _load(task_id: str) -> dict:
    prefix = "shape_" if task_id in SHAPE_IDS else "manip_"
    with np.load(os.path.join(DATA, f"{prefix}{task_id}.npz")) as z:
        return {k: z[k] for k in z.files}


def _pad(arrays: list[np.ndarray]) -> np.ndarray:
    """(N, Pmax, 2) from per-environment (P_i, 2), NaN past P_i."""
    out = np.full((len(arrays), max(a.shape[0] for a in arrays), 2), np.nan)
    for i, a in enumerate(arrays):
        out[i, :a.shape[0]] = a
    return out


class Replay:
    """The recorded rollouts of one task as batched snapshots."""

    def __init__(self, task_id: str):
        self.z = z = _load(task_id)
        self.n = int(z["n_rows"])
        self.names = ["robot"] + ([str(z["object"])] if "object" in z else [])
        self.steps = min(len(z[f"{i}_reward"]) for i in range(self.n))
        self.points = np.array([z[f"{i}_robot_pos"].shape[1] for i in range(self.n)])

    def snapshot(self, k: int) -> Snapshot:
        z = self.z
        key = {nm: ("robot" if nm == "robot" else "object") for nm in self.names}
        pos = {nm: _pad([z[f"{i}_{key[nm]}_pos"][k] for i in range(self.n)]) for nm in self.names}
        vel = {nm: _pad([z[f"{i}_{key[nm]}_vel"][k] for i in range(self.n)]) for nm in self.names}
        return Snapshot(pos=pos, vel=vel)

    def view(self, k: int, state: dict) -> StepView:
        """The view of step k (0-based): before = snapshot k, after = snapshot k + 1."""
        z = self.z
        return StepView(
            before=self.snapshot(k), after=self.snapshot(k + 1), initial=self.snapshot(0),
            robot_points=self.points, time=np.array([z[f"{i}_time"][k + 1] for i in range(self.n)]),
            unstable=np.array([z[f"{i}_unstable"][k] for i in range(self.n)]), state=state)

    def reset_view(self, state: dict) -> StepView:
        s = self.snapshot(0)
        return StepView(before=s, after=s, initial=s, robot_points=self.points,
                        time=np.zeros(self.n, dtype=np.int64), unstable=np.zeros(self.n, bool), state=state)

    def obs(self, k: int, i: int) -> np.ndarray:
        return self.z[f"{i}_obs"][k]


def _initial_state(task_id: str, rep: Replay) -> dict:
    z = rep.z
    if task_id == "Catcher-v0":
        return {"offsets": np.stack([z[f"{i}_offsets"] for i in range(rep.n)]).astype(np.int64)}
    if task_id == "BidirectionalWalker-v0":
        goals = [z[f"{i}_goals"] for i in range(rep.n)]
        padded = np.full((rep.n, 64), -1, dtype=np.int64)
        for i, g in enumerate(goals):
            padded[i, :len(g)] = g
        return {"goals": padded, "n_goals": np.array([len(g) for g in goals], dtype=np.int64),
                "goal": np.zeros(rep.n, dtype=np.int64)}
    return {}


def _check_obs(task_id: str, rep: Replay, obs, k: int, errors: list, ort_errors: list) -> None:
    for i in range(rep.n):
        ref = rep.obs(k, i)
        d = len(ref)
        assert obs.valid[i].sum() == d and obs.valid[i, :d].all(), f"{task_id} env {i}: valid mask"
        got = obs.values[i, :d]
        col = ORT_COLUMN.get(task_id)
        if col is not None:
            diff = abs(got[col] - ref[col]) % (2 * np.pi)
            ort_errors.append(min(diff, 2 * np.pi - diff))
            got, ref = np.delete(got, col), np.delete(ref, col)
        errors.append(np.abs(got - ref).max())


@pytest.mark.parametrize("task_id", MANIP_IDS + SHAPE_IDS)
def test_replay_matches_evogym(task_id):
    task = (MANIPULATION_TASKS | SHAPE_TASKS)[task_id]
    rep = Replay(task_id)
    z = rep.z
    for i in range(rep.n):
        assert task.observation_size(int(rep.points[i]), int(z[f"{i}_n_actuators"])) == int(z[f"{i}_obs_dim"])
    state = _initial_state(task_id, rep)
    obs_err, ort_err, rew_err = [], [], []
    _check_obs(task_id, rep, task.observe(rep.reset_view(state)), 0, obs_err, ort_err)
    for k in range(rep.steps):
        view = rep.view(k, state)
        _check_obs(task_id, rep, task.observe(view), k + 1, obs_err, ort_err)  # observe, then outcome
        reward, terminated = task.outcome(view)
        ref_r = np.array([z[f"{i}_reward"][k] for i in range(rep.n)])
        ref_t = np.array([z[f"{i}_terminated"][k] for i in range(rep.n)])
        rew_err.append(np.abs(reward - ref_r).max())
        assert np.array_equal(np.asarray(terminated, bool), ref_t), f"{task_id} step {k}: terminated"
        if task_id == "BidirectionalWalker-v0":
            ref_goal = np.array([z[f"{i}_current_goal"][k + 1] for i in range(rep.n)])
            assert np.array_equal(state["goal"], ref_goal), f"step {k}: goal index"
    assert max(obs_err) <= TOL, f"{task_id}: observation error {max(obs_err):.3g}"
    assert max(rew_err) <= TOL, f"{task_id}: reward error {max(rew_err):.3g}"
    if ort_err:
        assert max(ort_err) <= ORT_TOL, f"{task_id}: orientation error {max(ort_err):.3g}"


def test_biwalk_replay_passes_goals():
    """The recorded seeds pass goals: seed 1 its first on step 1, seed 11 two on step 1."""
    rep = Replay("BidirectionalWalker-v0")
    assert rep.z["0_current_goal"][1] >= 1 and rep.z["1_current_goal"][1] >= 2


def test_catcher_offsets_are_in_evogym_ranges():
    state = catcher_init_state(np.random.default_rng(0), 500)
    dx, dy = state["offsets"][:, 0], state["offsets"][:, 1]
    assert set(dx.tolist()) == set(range(-6, 5)) and set(dy.tolist()) == set(range(0, 6))
    assert catcher_offsets(state, 3) == (int(dx[3]), int(dy[3]))
    again = catcher_init_state(np.random.default_rng(0), 500)
    assert np.array_equal(again["offsets"], state["offsets"])


def test_biwalk_goals_follow_evogym_rule():
    state = biwalk_init_state(np.random.default_rng(1), 300)
    goals, n = state["goals"], state["n_goals"]
    assert goals.shape == (300, 64)
    for i in range(0, 300, 7):
        g = goals[i, :n[i]]
        assert ((g >= 20) & (g < 50)).all() and (goals[i, n[i]:] == -1).all()
        dist = np.cumsum(np.abs(np.diff(np.concatenate([[35], g]))))
        assert dist[-1] >= 100 and (len(dist) == 1 or dist[-2] < 100)


def test_unstable_step_subtracts_3_and_terminates():
    rep = Replay("Carrier-v0")
    before = rep.snapshot(5)
    view = StepView(before=before, after=before, initial=rep.snapshot(0), robot_points=rep.points,
                    time=np.array([5, 5]), unstable=np.array([True, False]))
    reward, terminated = MANIPULATION_TASKS["Carrier-v0"].outcome(view)
    assert np.allclose(reward, [-3.0, 0.0], atol=1e-12) and terminated.tolist() == [True, False]


def test_carrier_goal_adds_1_and_terminates():
    rep = Replay("Carrier-v0")
    view = rep.view(3, {})
    shifted = lambda s: Snapshot(pos={**s.pos, "robot": s.pos["robot"] + [10.0, 0.0]}, vel=s.vel)  # noqa: E731
    far = StepView(before=shifted(view.before), after=shifted(view.after), initial=view.initial,
                   robot_points=view.robot_points, time=view.time, unstable=view.unstable)
    r0, t0 = MANIPULATION_TASKS["Carrier-v0"].outcome(view)
    r1, t1 = MANIPULATION_TASKS["Carrier-v0"].outcome(far)
    assert not t0.any() and t1.all() and np.allclose(r1 - r0, 1.0, atol=1e-9)


def test_biwalk_passes_coincident_goals_in_one_step():
    """Goals 36, 36, 30: both 36s are passed in the step that reaches x = 3.6 (reward from the
    goal at 30); passing the last goal adds 1 and terminates."""
    pts = np.array([[[3.0, 0.1], [3.2, 0.1], [3.1, 0.2]]])
    moved = pts + [0.5, 0.0]
    snap0 = Snapshot(pos={"robot": pts}, vel={"robot": np.zeros_like(pts)})
    snap1 = Snapshot(pos={"robot": moved}, vel={"robot": np.zeros_like(pts)})
    state = {"goals": np.array([[36, 36, 30]]), "n_goals": np.array([3]), "goal": np.array([0])}
    task = MANIPULATION_TASKS["BidirectionalWalker-v0"]
    view = StepView(before=snap0, after=snap1, initial=snap0, robot_points=np.array([3]),
                    time=np.array([1]), unstable=np.array([False]), state=state)
    obs = task.observe(view)  # the goal at the step's start
    reward, terminated = task.outcome(view)
    x0, x1 = 3.1, 3.6
    assert obs.values[0, -3:].tolist() == pytest.approx([0.0, 3.6, 3.6 - x1])
    assert state["goal"].tolist() == [2] and not terminated[0]
    assert abs(reward[0] - (abs(3.0 - x0) - abs(3.0 - x1))) < 1e-12
    back = StepView(before=snap1, after=Snapshot(pos={"robot": pts}, vel=snap0.vel), initial=snap0,
                    robot_points=np.array([3]), time=np.array([2]), unstable=np.array([False]), state=state)
    reward, terminated = task.outcome(back)
    assert terminated[0] and abs(reward[0] - (abs(3.0 - x1) - abs(3.0 - x0) + 1.0)) < 1e-12


def test_hull_area_of_a_square_with_interior_and_edge_points():
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(3.0)), axis=-1).reshape(-1, 2) * 0.1
    rng = np.random.default_rng(0)
    batch = _pad([grid[rng.permutation(len(grid))], grid[:4]])  # 3 x 2 rectangle; 4 collinear points
    assert convex_hull_area(batch) == pytest.approx([0.06, 0.0], abs=1e-15)
