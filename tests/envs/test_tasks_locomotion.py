"""The locomotion tasks (envs.tasks.locomotion) replayed on EvoGym 2.0.0's own recorded states.

``tests/data/evogym_tasks/loco_reference.npz`` holds rollouts recorded with
``bench/evogym_task_oracle.py`` (regenerate: ``python tests/envs/test_tasks_locomotion.py``, which
needs the EvoGym venv at $EVOGYM_PYTHON, default /work/evogym_venv/bin/python). For every stored
step the StepView is built from EvoGym's snapshots as ``envs.tasks.base`` documents (before = the
snapshot at the step's start, after = at its end -- EvoGym's unstable step keeps its snapshot, so
there after == before; initial = snapshot 0), and the task's observation and reward must match
EvoGym's to 1e-9, its termination flag exactly. No EvoGym at test time.

Stored compactly: per case, the snapshots ``snaps`` kept (all of a short rollout; windows of a long
one), objects that never move stored once, float64 throughout; the robot's orientation series and
EvoGym's rewards/flags for every step (Flipper-v0's flip counter is rebuilt from the series).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from reference.tasks import Snapshot, StepView
from reference.tasks import LOCOMOTION_TASKS
from taichi_vox.envs.tasks.locomotion import LOCOMOTION_SPECS
from reference.tasks.sensing import (
    assemble_observation, ceiling_distances, floor_distances, orientation, relative_positions,
)

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data" / "evogym_tasks" / "loco_reference.npz"
TOL = 1e-9

MY_TASKS = tuple(LOCOMOTION_SPECS)


# ----------------------------------------------------------------------------- replay
def _load_cases():
    if not DATA.exists():
        return []
    z = np.load(DATA, allow_pickle=False)
    cases = []
    for j in range(int(z["n_cases"])):
        p = f"c{j}_"
        names = [str(n) for n in z[p + "names"]]
        pos = {}
        for k, name in enumerate(names):
            arr = z[f"{p}pos{k}"]
            if f"{p}moving{k}" in z.files:  # world object: first state + moving points per snapshot
                moving = z[f"{p}moving{k}"]
                arr = np.repeat(arr, len(z[p + "snaps"]), axis=0)
                arr[:, moving] = z[f"{p}moved{k}"]
            pos[name] = arr
        cases.append(dict(
            task=str(z[p + "task"]), label=str(z[p + "label"]), snaps=z[p + "snaps"], names=names, pos=pos,
            robot_vel=z[p + "robot_vel"], obs=z[p + "obs"], reward=z[p + "reward"],
            terminated=z[p + "terminated"], unstable=z[p + "unstable"], orientation=z[p + "orientation"],
        ))
    return cases


CASES = _load_cases()


def _snapshot(case, s: int) -> Snapshot:
    """EvoGym's snapshot s (index into the rollout) as a batch of one."""
    i = int(np.searchsorted(case["snaps"], s))
    assert case["snaps"][i] == s
    pos = {name: a[i][None] for name, a in case["pos"].items()}
    vel = {"robot": case["robot_vel"][i][None]}
    return Snapshot(pos=pos, vel=vel)


def _flips_before(case, k: int) -> int:
    """Flipper-v0's num_flips at the start of step k (1-based), rebuilt from EvoGym's series."""
    o = case["orientation"]
    n = 0
    for t in range(1, k):
        if o[t - 1] < math.pi / 3 and o[t] > 5 * math.pi / 3:
            n -= 1
        if o[t - 1] > 5 * math.pi / 3 and o[t] < math.pi / 3:
            n += 1
    return n


def _view(case, k: int, state=None) -> StepView:
    """The StepView of step k (k = 0: the reset view)."""
    init = _snapshot(case, 0)
    after = _snapshot(case, k)
    before = _snapshot(case, k - 1) if k > 0 else after
    unstable = bool(case["unstable"][k - 1]) if k > 0 else False
    n = case["robot_vel"].shape[1]
    return StepView(before=before, after=after, initial=init, robot_points=np.array([n]), time=np.array([k]),
                    unstable=np.array([unstable]), state=state if state is not None else {})


def _steps(case):
    snaps = set(int(s) for s in case["snaps"])
    return [k for k in range(1, len(case["reward"]) + 1) if k in snaps and k - 1 in snaps]


@pytest.mark.skipif(not CASES, reason="no reference data")
def test_reference_covers_every_locomotion_task():
    seen = {c["task"] for c in CASES}
    assert seen == set(MY_TASKS)
    assert any(c["unstable"].any() for c in CASES), "no case exercises the unstable step"


@pytest.mark.parametrize("case", CASES, ids=[f"{c['task']}-{c['label']}" for c in CASES])
def test_replay_matches_evogym(case):
    task = LOCOMOTION_TASKS[case["task"]]
    n = case["robot_vel"].shape[1]
    assert task.observation_size(n, 0) == case["obs"].shape[1]
    # the reset observation
    ob = task.observe(_view(case, 0))
    assert ob.valid.all()
    assert np.abs(ob.values[0] - case["obs"][0]).max() <= TOL
    steps = _steps(case)
    assert steps, "no step stored"
    for k in steps:
        state = None
        if task.init_state is not None:
            state = task.init_state(np.random.default_rng(0), 1)
            if "num_flips" in state:
                state["num_flips"][0] = _flips_before(case, k)
        view = _view(case, k, state)
        i = int(np.searchsorted(case["snaps"], k))
        ob = task.observe(view)
        err = np.abs(ob.values[0] - case["obs"][i]).max()
        assert err <= TOL, f"step {k}: observation off by {err:.3g}"
        reward, done = task.outcome(view)
        assert abs(reward[0] - case["reward"][k - 1]) <= TOL, f"step {k}: reward {reward[0]} != {case['reward'][k - 1]}"
        assert bool(done[0]) == bool(case["terminated"][k - 1]), f"step {k}: terminated {done[0]}"


@pytest.mark.skipif(not CASES, reason="no reference data")
def test_orientation_matches_evogym_series():
    """sensing.orientation on every stored snapshot against EvoGym's object_orientation_at_time."""
    worst = 0.0
    for case in CASES:
        init = case["pos"]["robot"][0:1]
        for i, s in enumerate(case["snaps"]):
            o = orientation(case["pos"]["robot"][i][None], init)[0]
            worst = max(worst, abs(o - case["orientation"][s]))
    assert worst <= TOL


# ----------------------------------------------------------------------------- batched, padded
@pytest.mark.skipif(not CASES, reason="no reference data")
def test_batched_padded_matches_one_at_a_time():
    """Two cases of different body sizes stepped as one padded batch give each one's values."""
    by_task = {}
    for c in CASES:
        by_task.setdefault(c["task"], []).append(c)
    for task_id in ("UpStepper-v0", "CaveCrawler-v0", "Climber-v2", "Balancer-v1"):
        pair = by_task[task_id][:2]
        ns = [c["robot_vel"].shape[1] for c in pair]
        if ns[0] == ns[1]:
            continue
        P = max(ns)
        k = 3

        def pad(a):
            out = np.full((P, 2), np.nan)
            out[:a.shape[0]] = a
            return out

        def batch(s_of):
            snaps = [_snapshot(c, s_of(c)) for c in pair]
            names = pair[0]["pos"].keys()
            pos = {nm: np.concatenate([pad(s.pos[nm][0])[None] if nm == "robot" else s.pos[nm] for s in snaps])
                   for nm in names}
            vel = {"robot": np.concatenate([pad(s.vel["robot"][0])[None] for s in snaps])}
            return Snapshot(pos=pos, vel=vel)

        view = StepView(before=batch(lambda c: k - 1), after=batch(lambda c: k), initial=batch(lambda c: 0),
                        robot_points=np.array(ns), time=np.array([k, k]),
                        unstable=np.array([bool(c["unstable"][k - 1]) for c in pair]))
        task = LOCOMOTION_TASKS[task_id]
        ob = task.observe(view)
        reward, done = task.outcome(view)
        for b, c in enumerate(pair):
            D = task.observation_size(ns[b], 0)
            assert ob.valid[b, :D].all() and not ob.valid[b, D:].any()
            assert np.abs(ob.values[b, :D] - c["obs"][k]).max() <= TOL
            assert (ob.values[b, D:] == 0).all()
            assert abs(reward[b] - c["reward"][k - 1]) <= TOL
            assert bool(done[b]) == bool(c["terminated"][k - 1])


# ----------------------------------------------------------------------------- synthetic rules
def _flat_view(robot_after, robot_before=None, initial=None, unstable=False, terrain=None):
    """A one-env view of a hand-made robot (and optional terrain objects)."""
    robot_before = robot_after if robot_before is None else robot_before
    initial = robot_before if initial is None else initial
    extra = terrain or {}

    def snap(r):
        return Snapshot(pos={"robot": r[None], **{k: v[None] for k, v in extra.items()}},
                        vel={"robot": np.zeros_like(r)[None]})

    return StepView(before=snap(robot_before), after=snap(robot_after), initial=snap(initial),
                    robot_points=np.array([len(robot_after)]), time=np.array([1]), unstable=np.array([unstable]))


def _square(x0, y0):
    """A 2x2-voxel square robot (3x3 points) with its bottom-left corner at (x0, y0), sim units."""
    xs, ys = np.meshgrid(np.arange(3) * 0.1 + x0, np.arange(3) * 0.1 + y0)
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


def test_goal_thresholds_and_bonuses():
    """Goal lines (c1.x > k * 0.1) terminate with the task's bonus, added to the step's dx."""
    for task_id, line, bonus in (("Walker-v0", 9.9, 1.0), ("UpStepper-v0", 6.9, 2.0), ("Traverser-v0", 5.9, 2.0)):
        spec = LOCOMOTION_SPECS[task_id]
        task = LOCOMOTION_TASKS[task_id]
        before = _square(line - 0.15, 1.0)  # COM at line - 0.05
        after = before + [0.1, 0.0]  # COM at line + 0.05
        terrain = {name: np.array([[0.0, 0.0]]) for part in spec.parts if not isinstance(part, str)
                   for name in part.terrain}
        r, d = task.outcome(_flat_view(after, before, initial=before, terrain=terrain))
        assert d[0] and abs(r[0] - (0.1 + bonus)) < 1e-12
        r, d = task.outcome(_flat_view(before, before, terrain=terrain))
        assert not d[0] and abs(r[0]) < 1e-12


def test_unstable_step_penalty_and_termination():
    for task_id, task in LOCOMOTION_TASKS.items():
        spec = LOCOMOTION_SPECS[task_id]
        robot = _square(2.0, 2.0)
        terrain = {name: np.array([[0.0, 0.0]]) for part in spec.parts if not isinstance(part, str)
                   for name in part.terrain}
        state = task.init_state(np.random.default_rng(0), 1) if task.init_state else {}
        view = _flat_view(robot, robot, unstable=True, terrain=terrain)
        view = StepView(**{**view.__dict__, "state": state})
        r, d = task.outcome(view)
        assert d[0], task_id
        assert abs(r[0] + 3.0) < 1e-12, (task_id, r[0])


def test_flip_rules():
    """A robot turned upside down (rotated by pi) terminates with -3 where EvoGym has a flip rule."""
    robot = np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.1], [0.0, 0.1], [0.1, 0.3]]) + [2.0, 2.0]
    c = robot.mean(axis=0)
    upside = 2 * c - robot  # rotated by pi about the COM
    assert abs(orientation(upside[None], robot[None])[0] - math.pi) < 1e-6
    for task_id in MY_TASKS:
        spec = LOCOMOTION_SPECS[task_id]
        if spec.flip is None:
            continue
        task = LOCOMOTION_TASKS[task_id]
        terrain = {name: np.array([[0.0, 0.0]]) for part in spec.parts if not isinstance(part, str)
                   for name in part.terrain}
        r, d = task.outcome(_flat_view(upside, upside, initial=robot, terrain=terrain))
        assert d[0] and abs(r[0] + 3.0) < 1e-12, task_id


def test_falls_and_flipper_edge():
    low = _square(2.0, 0.0)  # COM y = 0.1 < 0.4
    for task_id in ("PlatformJumper-v0", "GapJumper-v0"):
        spec = LOCOMOTION_SPECS[task_id]
        terrain = {name: np.array([[0.0, 0.0]]) for name in spec.parts[-1].terrain}
        r, d = LOCOMOTION_TASKS[task_id].outcome(_flat_view(low, low, terrain=terrain))
        assert d[0] and abs(r[0] + 3.0) < 1e-12
    flipper = LOCOMOTION_TASKS["Flipper-v0"]
    state = flipper.init_state(np.random.default_rng(0), 1)
    left = _square(-0.1, 1.0)  # COM x = 0.0 < 0.1: terminated, no penalty
    view = StepView(**{**_flat_view(left, left).__dict__, "state": state})
    r, d = flipper.outcome(view)
    assert d[0] and abs(r[0]) < 1e-12


def test_flipper_counts_turns():
    """Passing orientation 0 upwards (from > 5pi/3 to < pi/3) counts a turn: reward is the small
    unrolled gain, not -2pi."""
    flipper = LOCOMOTION_TASKS["Flipper-v0"]
    base = np.array([[0.0, 0.0], [0.3, 0.0], [0.3, 0.1], [0.0, 0.1]]) + [2.0, 2.0]
    c = base.mean(axis=0)

    def rot(a):
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return (base - c) @ R.T + c

    a0, a1 = rot(-0.05), rot(0.05)  # EvoGym: counter-clockwise turn -> orientation decreases
    o0 = orientation(a0[None], base[None])[0]
    o1 = orientation(a1[None], base[None])[0]
    state = flipper.init_state(np.random.default_rng(0), 1)
    view = StepView(**{**_flat_view(a1, a0, initial=base).__dict__, "state": state})
    r, _ = flipper.outcome(view)
    if o0 < math.pi / 3 and o1 > 5 * math.pi / 3:
        assert state["num_flips"][0] == -1
    elif o0 > 5 * math.pi / 3 and o1 < math.pi / 3:
        assert state["num_flips"][0] == 1
    else:
        pytest.fail(f"no crossing: {o0}, {o1}")
    assert abs(r[0]) < 0.2


def test_floor_and_ceiling_sensing_by_hand():
    """A robot with COM at (5.3, 3.0) voxels: columns (2.8, 3.8) ... (6.8, 7.8) hold terrain
    points x = 3 .. 7 (x = 7 missing: that column sees nothing, the sight range). Floor tops at
    y = 1 voxel for x < 5, 2 from x = 5; a ceiling at y = 6 voxels. Points that sit exactly on a
    column edge are avoided on purpose: EvoGym's /0.1 rounding decides their side."""
    robot = np.array([[4.8, 2.5], [5.8, 2.5], [4.8, 3.5], [5.8, 3.5]]) * 0.1
    xs = np.array([0, 1, 2, 3, 4, 5, 6, 8, 9, 10], dtype=float)
    floor = np.stack([xs, np.where(xs < 5, 1.0, 2.0)], axis=1) * 0.1
    ceil = np.stack([xs, np.full_like(xs, 6.0)], axis=1) * 0.1
    f = floor_distances(robot[None], [floor[None]], 2)[0]
    assert np.allclose(f, np.array([2.0, 2.0, 1.0, 1.0, 5.0]) * 0.1, atol=1e-12)
    c = ceiling_distances(robot[None], [ceil[None]], 2)[0]
    assert np.allclose(c, np.array([3.0, 3.0, 3.0, 3.0, 5.0]) * 0.1, atol=1e-12)
    c = ceiling_distances(robot[None], [ceil[None]], 2, sight_range=2)[0]
    assert np.allclose(c, 0.2, atol=1e-12)
    # terrain given as one array or as several objects: the same
    f2 = floor_distances(robot[None], [floor[None, :4], floor[None, 4:]], 2)[0]
    assert np.array_equal(f, f2)


def test_assemble_packs_valid_entries_first():
    pts = np.full((2, 3, 2), np.nan)
    pts[0] = [[0, 0], [1, 0], [2, 3]]
    pts[1, :2] = [[0, 0], [2, 2]]
    v, ok = assemble_observation(np.array([[7.0], [8.0]]), relative_positions(pts), np.array([[9.0], [9.5]]))
    assert ok[0].all() and ok[1, :6].all() and not ok[1, 6:].any()
    assert np.allclose(v[0], [7, -1, 0, 1, -1, -1, 2, 9])
    assert np.allclose(v[1], [8, -1, 1, -1, 1, 9.5, 0, 0])


# ----------------------------------------------------------------------------- regeneration
BODIES = {
    "biped": np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
    "mixed": np.array([[0, 1, 2, 4, 0], [3, 3, 4, 2, 1], [1, 0, 3, 0, 4], [4, 2, 1, 3, 3], [3, 0, 0, 0, 4]]),
    "small": np.array([[1, 3, 4], [3, 0, 4]]),
    "tall": np.array([[3, 3], [3, 3], [3, 3], [4, 4], [4, 4]]),
    "thin": np.array([[3], [3], [3], [3], [4]]),
    "square": np.array([[3, 3], [3, 3]]),
}
COLUMN = np.array([[2, 4]] * 7)  # goes unstable under a 0.6/1.6 wave on Walker-v0 (step ~45)


def _wave(steps, n_act, period=10):
    return np.where((np.arange(steps) // period) % 2 == 0, 0.6, 1.6)[:, None] * np.ones((1, n_act))


def _actuators(body):
    return int(np.isin(body, (3, 4)).sum())


def _job_rows():
    rng = np.random.default_rng(14)
    rows = []
    for task in MY_TASKS:
        for label in ("biped", "mixed") if task not in ("Climber-v2",) else ("small", "mixed"):
            b = BODIES[label]
            rows.append(dict(task=task, body=b, steps=15, actions=rng.uniform(0.6, 1.6, (15, _actuators(b))),
                             label=label, keep=None))
    rows.append(dict(task="Walker-v0", body=COLUMN, steps=200, actions=_wave(200, 14), label="column-wave",
                     keep="events"))
    # long runs (events past step 30): keep windows only
    for task, label, steps in (("Flipper-v0", "small", 600), ("Balancer-v1", "small", 300),
                               ("GapJumper-v0", "small", 400), ("UpStepper-v0", "biped", 400),
                               ("PlatformJumper-v0", "mixed", 400)):
        b = BODIES[label]
        rows.append(dict(task=task, body=b, steps=steps, actions=_wave(steps, _actuators(b), 8),
                         label=label + "-wave", keep="events"))
    # flip terminations (a tall body tips over under an alternating wave), an unstable step in
    # UpStepper-v0, and a 2x2 square (its centre point sits at the COM: the orientation's NaN case)
    for task in ("Hurdler-v0", "DownStepper-v0", "ObstacleTraverser-v0", "PlatformJumper-v0", "UpStepper-v0"):
        rows.append(dict(task=task, body=BODIES["tall"], steps=400, actions=_alternating(400, 10, 15),
                         label="tall-tip", keep="events"))
    rows.append(dict(task="UpStepper-v0", body=BODIES["thin"], steps=400, actions=_alternating(400, 5, 15),
                     label="thin-unstable", keep="events"))
    rows.append(dict(task="Balancer-v0", body=BODIES["square"], steps=12, actions=np.ones((12, 4)),
                     label="square", keep=None))
    return rows


def _alternating(steps, n_act, period):
    """The 0.6/1.6 wave, every other actuator in counter-phase."""
    a = _wave(steps, n_act, period)
    a[:, ::2] = 2.2 - a[:, ::2]
    return a


def _keep_snaps(res, i, keep, T):
    if keep is None:
        return np.arange(T + 1)
    keep_set = {0, 1, 2, T - 2, T - 1, T}
    o = res[f"orientation_{i}"]
    term = res[f"terminated_{i}"]
    for k in range(1, T + 1):
        crossing = (o[k - 1] < math.pi / 3 and o[k] > 5 * math.pi / 3) or (o[k - 1] > 5 * math.pi / 3 and o[k] < math.pi / 3)
        if (crossing and res["tasks"][i] == "Flipper-v0") or term[k - 1]:
            keep_set |= {k - 2, k - 1, k}
    for k in range(25, T, 50):  # a few ordinary mid-run steps
        keep_set |= {k - 1, k}
    return np.array(sorted(s for s in keep_set if 0 <= s <= T))


def regenerate(python: str | None = None) -> None:
    python = python or os.environ.get("EVOGYM_PYTHON", "/work/evogym_venv/bin/python")
    sys.path.insert(0, str(REPO / "bench"))
    from evogym_task_oracle import write_job  # numpy only

    rows = _job_rows()
    with tempfile.TemporaryDirectory() as tmp:
        job, res_path = os.path.join(tmp, "job.npz"), os.path.join(tmp, "res.npz")
        write_job(job, rows)
        subprocess.run([python, str(REPO / "bench" / "evogym_task_oracle.py"), job, res_path, "--workers", "2",
                        "--quiet"], check=True)
        res = dict(np.load(res_path, allow_pickle=False))
    out = {}
    j = 0
    for i, row in enumerate(rows):
        if str(res["status"][i]) != "ok":
            print(f"row {i} {row['task']} {row['label']}: {res['status'][i]} {res['message'][i]}")
            continue
        T = int(res["steps_done"][i])
        snaps = _keep_snaps(res, i, row["keep"], T)
        names = [str(n) for n in res[f"object_names_{i}"]]
        npts = res[f"object_n_points_{i}"]
        offs = np.concatenate([[0], np.cumsum(npts)])
        pos, vel = res[f"pos_{i}"], res[f"vel_{i}"]
        p = f"c{j}_"
        keep_names = []
        for k, name in enumerate(names):
            sl = slice(offs[k], offs[k + 1])
            a = pos[:, sl]
            if name != "robot" and not any(name in (part.terrain if not isinstance(part, str) else ())
                                           for part in LOCOMOTION_SPECS[row["task"]].parts):
                continue  # an object no task function reads
            idx = len(keep_names)
            keep_names.append(name)
            if name == "robot":
                out[f"{p}pos{idx}"] = a[snaps]
            else:  # a world object: its first state, and the points that ever move per snapshot
                moving = np.flatnonzero((a != a[0]).any(axis=(0, 2)))
                out[f"{p}pos{idx}"] = a[:1].copy()
                out[f"{p}moving{idx}"] = moving
                out[f"{p}moved{idx}"] = a[snaps][:, moving]
            if name == "robot":
                out[p + "robot_vel"] = vel[snaps, sl]
        out[p + "names"] = np.array(keep_names)
        out[p + "task"], out[p + "label"] = np.array(row["task"]), np.array(row["label"])
        out[p + "snaps"] = snaps
        out[p + "obs"] = res[f"obs_{i}"][snaps]
        for key in ("reward", "terminated", "unstable", "orientation"):
            out[p + key] = res[f"{key}_{i}"]
        print(f"case {j}: {row['task']:22s} {row['label']:14s} {T:4d} steps, {len(snaps)} snapshots kept, "
              f"terminated {bool(res[f'terminated_{i}'].any())}, unstable {bool(res[f'unstable_{i}'].any())}")
        j += 1
    out["n_cases"] = np.array(j)
    DATA.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(DATA, **out)
    print(f"wrote {DATA} ({DATA.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    regenerate(sys.argv[1] if len(sys.argv) > 1 else None)
