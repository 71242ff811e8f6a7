"""Point-level parity of taichi_vox against EvoGym 2.0.0 in all 32 task worlds.

Run with the project's Python::

    python bench/parity_worlds.py [--venv /work/evogym_venv] [--tasks all|A,B] [--bodies 6]
                                  [--steps 50] [--seed 0] [--tol 1e-6] [--workers 2]
                                  [--timeout 120] [--custom-connections] [--no-probe]
                                  [--oracle-only] [--rerun-oracle] [--out bench/out/parity_worlds.md]
                                  [--chaos-check [--chaos-delta 1e-15] [--chaos-step 1]]

For every task in EvoGym's ``BASELINE_ENV_NAMES`` (the list is read from the venv and checked
against the copy below): ``--bodies`` - 1 sampled 5x5 bodies (seeded, own sampler with the
material distribution of ``evogym.utils.sample_robot``: each cell empty with probability 3/7 and
rigid / soft / H / V with 1/7 each, redrawn until 4-connected with an actuator; like EvoGym's
sampler it keeps empty border rows and columns, so such a body starts above the spot where the
task places robots) and one hand-made 5x5 biped, each driven by seeded random target length
multipliers, uniform in [0.6, 1.6], one per actuator and env step. Two extra bodies: the 7x2
column ``[[2, 4]] * 7`` under the fixed 0.6 / 1.6 square wave (5 env steps each), which goes
unstable early in several worlds so that the unstable-flag comparison is not vacuous (skipped in a
world where EvoGym refuses to place it; ``--no-probe`` drops it), and, with
``--custom-connections``, the biped with one connection cut (EvoGym's ``connections`` argument).

EvoGym runs in the venv through ``bench/evogym_world_oracle.py`` (every rollout in its own child
process, ``--workers`` at a time, each killed after ``--timeout`` s; crashes are reported, not
hidden). The job and EvoGym's result are kept in ``bench/out/parity_worlds_<digest>_{job,evogym}.npz``
(digest of the job and the oracle's source) and reused by any later run of the same job
(``--rerun-oracle`` forces a new run). taichi_vox runs one
``taichi_vox.evaluation.rollout_points`` call per world (per distinct package placement on
Catcher-v0) on the CPU in f64 (:func:`taichi_vox_rollout`, the only place that touches
taichi_vox).

Per world: max |point error| over every object, every body and the reset state plus every env
step, the object and body where it is largest, and whether the unstable flag and the number of
simulated env steps agree. A world passes when every body runs in both simulators, every object
agrees to ``--tol`` and every unstable flag / step agrees; ERROR means a side could not run it.
The table is printed and written as markdown to ``--out``, per-body, per-object errors to
``parity_worlds_bodies.csv`` next to it. Exit code 0 only if every world passes.
``--oracle-only`` runs just EvoGym (no taichi_vox) and tabulates the worlds and rollouts.

``--chaos-check`` runs EvoGym a second time on the same job, perturbed: right after env step
``--chaos-step`` (default 1) every movable object (no fixed voxel; the robot included) is moved by
``--chaos-delta`` (default 1e-15) in x with the simulator's own ``Sim.translate_object``. Every
object of the perturbed rollout is compared with the unperturbed one exactly as taichi_vox is
(same tolerance, same steps), giving the column "EvoGym vs itself (perturbed)". A failing world
is marked ``FAIL (chaotic: EvoGym diverges from itself by X at step S)`` when EvoGym's own
divergence is of the same order (max errors within ``--chaos-ratio``, default 10x, of each other)
and timing (first env steps over the tolerance within ``--chaos-window``, default 5 steps), and
every body whose unstable flag / step disagrees with taichi_vox also changes it under the
perturbation; otherwise it stays a plain FAIL. Why step 1 and not the reset: EvoGym places
objects exactly on the grid, so at reset corners meet other objects' corners and edges exactly
and the ground's top exactly (evogym-physics.md, section 9); any shift at reset, 1e-15 included,
changes which points count as inside a cell on the first substep, a discrete change of the
contact forces, and 29 of the 32 worlds diverge from step 1 on (Walker-v0's robot by 2e-2; the
port, which reproduces the placement bit-exactly, does not face that). After one
env step the bodies have left those exact ties and a 1e-15 shift is what summation order does
(``--chaos-step 0`` gives the shift at reset anyway).
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
ORACLE = HERE / "evogym_world_oracle.py"
RUNNER = HERE / "evogym_runner.py"
OUT_DIR = HERE / "out"
DEFAULT_VENV = os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv")

# evogym.utils.BASELINE_ENV_NAMES of evogym 2.0.0 (checked against the venv at run time)
BASELINE_ENV_NAMES = (
    "Walker-v0", "BridgeWalker-v0", "BidirectionalWalker-v0", "Carrier-v0", "Carrier-v1", "Pusher-v0",
    "Pusher-v1", "Thrower-v0", "Catcher-v0", "BeamToppler-v0", "BeamSlider-v0", "Lifter-v0", "Climber-v0",
    "Climber-v1", "Climber-v2", "UpStepper-v0", "DownStepper-v0", "ObstacleTraverser-v0",
    "ObstacleTraverser-v1", "Hurdler-v0", "PlatformJumper-v0", "GapJumper-v0", "Traverser-v0",
    "CaveCrawler-v0", "AreaMaximizer-v0", "AreaMinimizer-v0", "WingspanMazimizer-v0", "HeightMaximizer-v0",
    "Flipper-v0", "Jumper-v0", "Balancer-v0", "Balancer-v1",
)

BIPED = np.array([[3, 3, 3, 3, 3],
                  [3, 3, 3, 3, 3],
                  [3, 3, 0, 3, 3],
                  [3, 3, 0, 3, 3],
                  [3, 3, 0, 3, 3]], dtype=np.int64)
# unstable probe: goes unstable on Walker-v0 at env step 34 under the fixed square wave (EvoGym
# 2.0.0), so the unstable-flag comparison is not vacuous; skipped where it does not fit the world
PROBE = np.array([[2, 4]] * 7, dtype=np.int64)
BODY_SHAPE = (5, 5)
# sample_robot's distribution: weights (0.6, 0.2, 0.2, 0.2, 0.2) for (empty, rigid, soft, H, V)
MATERIAL_P = np.array([0.6, 0.2, 0.2, 0.2, 0.2]) / 1.4
ACTION_LO, ACTION_HI = 0.6, 1.6


# ----------------------------------------------------------------------------- bodies
def is_connected(body: np.ndarray) -> bool:
    """True when the non-empty cells form one 4-connected component (and there is one)."""
    cells = {(int(r), int(c)) for r, c in zip(*np.nonzero(body))}
    if not cells:
        return False
    start = min(cells)
    seen, todo = {start}, deque([start])
    while todo:
        r, c = todo.popleft()
        for nb in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if nb in cells and nb not in seen:
                seen.add(nb)
                todo.append(nb)
    return len(seen) == len(cells)


def sample_body(rng: np.random.Generator, shape=BODY_SHAPE) -> np.ndarray:
    """i.i.d. cells with sample_robot's weights, redrawn until connected with an actuator."""
    while True:
        body = rng.choice(5, size=shape, p=MATERIAL_P).astype(np.int64)
        if np.isin(body, (3, 4)).any() and is_connected(body):
            return body


def sample_bodies(n: int, seed: int, stream: int) -> list[np.ndarray]:
    """``n`` bodies from `sample_body`, from the generator of (seed, stream): each benchmark
    passes its own stream, so that their bodies stay what they were."""
    rng = np.random.default_rng([seed, stream])
    return [sample_body(rng) for _ in range(n)]


def full_connections(body: np.ndarray) -> np.ndarray:
    """(2, k) pairs of 4-adjacent non-empty cells (flat row-major indices), each cell's right
    neighbour then its lower neighbour, cells in reading order (the default EvoGym assumes)."""
    h, w = body.shape
    pairs = []
    for r in range(h):
        for c in range(w):
            if body[r, c] == 0:
                continue
            if c + 1 < w and body[r, c + 1] != 0:
                pairs.append((r * w + c, r * w + c + 1))
            if r + 1 < h and body[r + 1, c] != 0:
                pairs.append((r * w + c, (r + 1) * w + c))
    return np.array(pairs, dtype=np.int64).T.reshape(2, -1)


def cut_biped_connections() -> np.ndarray:
    """The biped's full connection list without the pair between cells (0, 2) and (1, 2)."""
    conn = full_connections(BIPED)
    w = BIPED.shape[1]
    cut = (0 * w + 2, 1 * w + 2)
    keep = ~((conn[0] == cut[0]) & (conn[1] == cut[1]))
    assert keep.sum() == conn.shape[1] - 1
    return conn[:, keep]


def world_bodies(task_index: int, n_bodies: int, seed: int, custom_connections: bool, probe: bool):
    """[dict(label, body, connections or None, controller, optional)] for one world: sampled bodies,
    the biped, optionally the biped with a cut connection and the unstable probe."""
    rng = np.random.default_rng([seed, task_index, 0])
    out = [dict(label=f"sample{k}", body=sample_body(rng)) for k in range(max(0, n_bodies - 1))]
    out.append(dict(label="biped", body=BIPED.copy()))
    if custom_connections:
        out.append(dict(label="biped-cut", body=BIPED.copy(), connections=cut_biped_connections()))
    if probe:
        out.append(dict(label="column7x2", body=PROBE.copy(), controller="fixed", optional=True))
    for d in out:
        d.setdefault("connections", None)
        d.setdefault("controller", "random")
        d.setdefault("optional", False)
    return out


def body_actions(controller: str, seed: int, task_index: int, body_index: int, steps: int, n_act: int) -> np.ndarray:
    """(steps, n_act) multipliers: seeded uniform [0.6, 1.6], or the fixed 0.6 / 1.6 square wave
    (5 env steps each, starting contracted)."""
    if controller == "fixed":
        wave = np.where((np.arange(steps) // 5) % 2 == 0, ACTION_LO, ACTION_HI)
        return np.repeat(wave[:, None], n_act, axis=1)
    rng = np.random.default_rng([seed, task_index, 1, body_index])
    return rng.uniform(ACTION_LO, ACTION_HI, size=(steps, n_act))


# ----------------------------------------------------------------------------- job
def build_job(tasks: list[str], n_bodies: int, steps: int, seed: int, custom_connections: bool, probe: bool):
    """(job arrays for the oracle, per-row metadata)."""
    rows = []
    for name in tasks:
        ti = BASELINE_ENV_NAMES.index(name)
        for bi, d in enumerate(world_bodies(ti, n_bodies, seed, custom_connections, probe)):
            n_act = int(np.isin(d["body"], (3, 4)).sum())
            rows.append(dict(d, task=name, task_index=ti, body_index=bi, n_act=n_act,
                             actions=body_actions(d["controller"], seed, ti, bi, steps, n_act),
                             py_seed=seed * 100_000 + ti * 100 + bi))
    N = len(rows)
    hmax = max(r["body"].shape[0] for r in rows)
    wmax = max(r["body"].shape[1] for r in rows)
    amax = max(r["n_act"] for r in rows)
    bodies = np.zeros((N, hmax, wmax), dtype=np.int64)
    actions = np.ones((N, steps, amax), dtype=np.float64)
    for i, r in enumerate(rows):
        h, w = r["body"].shape
        bodies[i, :h, :w] = r["body"]
        actions[i, :, :r["n_act"]] = r["actions"]
    conn_counts = np.array([-1 if r["connections"] is None else r["connections"].shape[1] for r in rows],
                           dtype=np.int64)
    flat = [r["connections"] for r in rows if r["connections"] is not None]
    job = dict(
        tasks=np.array([r["task"] for r in rows]), bodies=bodies,
        body_shapes=np.array([r["body"].shape for r in rows], dtype=np.int64),
        steps=np.full(N, steps, dtype=np.int64), actions=actions,
        seeds=np.array([r["py_seed"] for r in rows], dtype=np.int64),
        labels=np.array([r["label"] for r in rows]), conn_counts=conn_counts,
        connections=np.concatenate(flat, axis=1) if flat else np.zeros((2, 0), dtype=np.int64),
    )
    return job, rows


def job_digest(job: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(job):
        a = np.ascontiguousarray(job[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    h.update(ORACLE.read_bytes())  # a changed oracle invalidates the cached result
    h.update(RUNNER.read_bytes())  # and so does a changed runner (the oracle's child processes, job I/O)
    return h.hexdigest()


# ----------------------------------------------------------------------------- oracle
def venv_python(venv: Path) -> Path:
    py = venv / "bin" / "python"
    if not py.exists():
        raise SystemExit(f"[parity_worlds] no Python at {py}: pass --venv DIR of a venv with evogym==2.0.0")
    return py


def venv_tasks(py: Path) -> list[str]:
    proc = subprocess.run([str(py), str(ORACLE), "--list-tasks"], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"[parity_worlds] the venv cannot list EvoGym's tasks:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_oracle(py: Path, job: dict, workers: int, timeout: float, rerun: bool, stem: str) -> tuple[dict, Path]:
    """EvoGym's result for ``job``: cached under bench/out/ by the job's digest (bodies, actions,
    seeds, tasks and the oracle's source), so a rerun of the same command skips EvoGym."""
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    digest = job_digest(job)
    tag = f"{stem}_{digest[:12]}"
    job_path, res_path, meta_path = (OUT_DIR / f"{tag}_job.npz", OUT_DIR / f"{tag}_evogym.npz",
                                     OUT_DIR / f"{tag}_evogym.json")
    if not rerun and res_path.exists() and meta_path.exists():
        meta = json.loads(meta_path.read_text())
        if meta.get("job_digest") == digest:
            print(f"[parity_worlds] reusing EvoGym's result {res_path.relative_to(ROOT)} (same job; "
                  f"recorded {meta.get('recorded')}, --rerun-oracle to redo)", flush=True)
            with np.load(res_path, allow_pickle=False) as r:
                return {k: r[k] for k in r.files}, res_path
    np.savez(job_path, **job)
    n = len(job["tasks"])
    print(f"[parity_worlds] EvoGym: {n} rollouts with {workers} worker(s), timeout {timeout:g} s each ...",
          flush=True)
    cmd = [str(py), str(ORACLE), str(job_path), str(res_path), "--workers", str(workers),
           "--timeout", str(timeout), "--quiet"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0 or not res_path.exists():
        raise SystemExit(f"[parity_worlds] evogym_world_oracle failed ({proc.returncode}):\n{proc.stderr}")
    for line in proc.stderr.strip().splitlines():
        print("[parity_worlds]", line, flush=True)
    meta_path.write_text(json.dumps(dict(job_digest=digest, recorded=time.strftime("%Y-%m-%d %H:%M:%S"),
                                         wall_s=round(time.perf_counter() - t0, 2), rows=n)) + "\n")
    print(f"[parity_worlds] EvoGym's result: {res_path.relative_to(ROOT)}", flush=True)
    with np.load(res_path, allow_pickle=False) as r:
        return {k: r[k] for k in r.files}, res_path


def oracle_objects(evo: dict, i: int) -> dict[str, np.ndarray]:
    """Row i's points split per object: name -> (steps + 1, n_points, 2), in creation order."""
    names = [str(x) for x in evo[f"object_names_{i}"]]
    counts = evo[f"object_n_points_{i}"]
    pts = evo[f"points_{i}"]
    out, off = {}, 0
    for name, k in zip(names, counts):
        out[name] = pts[:, off:off + int(k)]
        off += int(k)
    return out


# ----------------------------------------------------------------------------- taichi_vox
def taichi_vox_rollout(bodies, world, actions, connections, catcher_offsets):
    """The only call into taichi_vox: every object's points in one batched rollout."""
    from taichi_vox.evaluation import rollout_points

    return rollout_points(bodies, world, actions, connections=connections, arch="cpu", precision="f64",
                          catcher_offsets=catcher_offsets)


def replay_rollout(evo: dict, members: list[int], perturb: float = 0.0):
    """--self-check stand-in for rollout_points: EvoGym's own traces in the contract's layout
    (every object padded to its largest instance with NaN), optionally shifted by ``perturb``
    from env step 10 on, so the comparison can be checked without taichi_vox."""
    from types import SimpleNamespace

    per = [oracle_objects(evo, i) for i in members]
    points = {}
    for name in per[0]:
        pmax = max(p[name].shape[1] for p in per)
        arr = np.full((len(members), per[0][name].shape[0], pmax, 2), np.nan)
        for j, p in enumerate(per):
            arr[j, :, :p[name].shape[1]] = p[name]
        arr[:, 10:] += perturb
        points[name] = arr
    return SimpleNamespace(points=points, unstable=np.array([bool(evo["unstable"][i]) for i in members]),
                           steps=np.array([int(evo["steps_simulated"][i]) for i in members]))


SELF_CHECK: float | None = None  # set by --self-check: replay EvoGym's traces instead of taichi_vox


def run_taichi_vox(task: str, idx: list[int], rows: list[dict], evo: dict):
    """{row index: (points dict name -> (steps+1, n, 2), unstable, steps)} for the ok rows of one
    world; one rollout_points call per distinct Catcher-v0 placement (else one call)."""
    groups: dict[tuple | None, list[int]] = {}
    for i in idx:
        key = tuple(int(v) for v in evo["offsets"][i]) if bool(evo["has_offsets"][i]) else None
        groups.setdefault(key, []).append(i)
    out = {}
    for key, members in groups.items():
        amax = max(1, max(rows[i]["n_act"] for i in members))
        steps = rows[members[0]]["actions"].shape[0]
        acts = np.ones((len(members), steps, amax), dtype=np.float64)
        for j, i in enumerate(members):
            acts[j, :, :rows[i]["n_act"]] = rows[i]["actions"]
        conns = [rows[i]["connections"] for i in members]
        if SELF_CHECK is not None:
            res = replay_rollout(evo, members, SELF_CHECK)
        else:
            res = taichi_vox_rollout([rows[i]["body"] for i in members], task, acts,
                                     None if all(c is None for c in conns) else conns, key)
        for j, i in enumerate(members):
            pts = {str(name): np.asarray(p[j], dtype=np.float64) for name, p in res.points.items()}
            out[i] = (pts, bool(np.asarray(res.unstable)[j]), int(np.asarray(res.steps)[j]))
    return out


# ----------------------------------------------------------------------------- comparison
def nan_absdiff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b|; 0 where both are NaN (episode over), inf where exactly one is."""
    na, nb = np.isnan(a), np.isnan(b)
    d = np.abs(np.where(na | nb, 0.0, a - b))
    d[na != nb] = np.inf
    return d


def compare_object(evo_pts: np.ndarray, tv_pts: np.ndarray, tol: float) -> tuple[float, int | None, str]:
    """(max error, first env step (0 = reset) with error > tol or None, note).

    ``tv_pts`` may hold more points than EvoGym's object (a batch pads every object to its
    largest instance); the extra columns must be NaN."""
    n_rows, n_pts = evo_pts.shape[:2]
    if tv_pts.ndim != 3 or tv_pts.shape[0] != n_rows or tv_pts.shape[1] < n_pts or tv_pts.shape[2] != 2:
        return np.inf, 0, f"shape {tv_pts.shape} vs EvoGym {evo_pts.shape}"
    note = ""
    if tv_pts.shape[1] > n_pts:
        if not np.isnan(tv_pts[:, n_pts:]).all():
            return np.inf, 0, f"{tv_pts.shape[1]} points (padding not NaN) vs EvoGym {n_pts}"
        tv_pts = tv_pts[:, :n_pts]
    d = nan_absdiff(evo_pts, tv_pts).reshape(n_rows, -1).max(axis=1)
    over = np.nonzero(d > tol)[0]
    return float(d.max()), (int(over[0]) if len(over) else None), note


def skipped(row: dict, evo: dict, i: int) -> bool:
    """An optional body (the probe) that EvoGym refuses to place in this world."""
    return row["optional"] and str(evo["status"][i]) == "error" and "overlaps" in str(evo["message"][i])


def compare_world(task: str, idx: list[int], rows: list[dict], evo: dict, tol: float) -> tuple[dict, list[dict]]:
    skip = [i for i in idx if skipped(rows[i], evo, i)]
    idx = [i for i in idx if i not in skip]
    bad_oracle = [i for i in idx if str(evo["status"][i]) != "ok"]
    ok_idx = [i for i in idx if i not in bad_oracle]
    names = [str(x) for x in evo[f"object_names_{ok_idx[0]}"]] if ok_idx else []
    summary = dict(task=task, objects=names, n_bodies=len(idx), err=np.nan, worst="", agree=0, n_cmp=0,
                   n_unstable_evo=int(sum(bool(evo["unstable"][i]) for i in ok_idx)), verdict="ERROR", note="",
                   first=None, flag_bad=[], chaos=None)
    notes = [f"EvoGym {evo['status'][i]} on {rows[i]['label']}: {evo['message'][i]}" for i in bad_oracle]
    notes += [f"{rows[i]['label']} skipped (does not fit the world)" for i in skip]
    details = []
    try:
        tv = run_taichi_vox(task, ok_idx, rows, evo) if ok_idx else {}
    except Exception as exc:  # the port cannot run this world (yet)
        notes.append(f"taichi_vox: {type(exc).__name__}: {exc}")
        summary["note"] = "; ".join(notes)
        return summary, details
    worst, failed = (-1.0, ""), False
    for i in ok_idx:
        tv_pts, tv_unstable, tv_steps = tv[i]
        evo_objs = oracle_objects(evo, i)
        e_unstable, e_steps = bool(evo["unstable"][i]), int(evo["steps_simulated"][i])
        flags_ok = tv_unstable == e_unstable and tv_steps == e_steps
        if not flags_ok:
            summary["flag_bad"].append(i)
        summary["agree"] += int(flags_ok)
        summary["n_cmp"] += 1
        failed |= not flags_ok
        if not flags_ok:
            notes.append(f"{rows[i]['label']}: EvoGym {'unstable at step' if e_unstable else 'stable for'} {e_steps}, "
                         f"taichi_vox {'unstable at step' if tv_unstable else 'stable for'} {tv_steps}")
        common = min(e_steps, tv_steps) + 1  # points are compared where both rollouts still run
        missing = [n for n in evo_objs if n not in tv_pts]
        extra = [n for n in tv_pts if n not in evo_objs]
        if missing or extra:
            failed = True
            notes.append(f"{rows[i]['label']}: objects missing {missing}, unexpected {extra}")
        for name, e in evo_objs.items():
            if name not in tv_pts:
                continue
            err, first, note = compare_object(e[:common], tv_pts[name][:common], tol)
            failed |= not err <= tol
            if first is not None and (summary["first"] is None or first < summary["first"]):
                summary["first"] = first
            if err > worst[0]:
                worst = (err, f"{name} ({rows[i]['label']}" + (f", step {first}" if first is not None else "") + ")")
            details.append(dict(task=task, body=rows[i]["label"], cells="".join(map(str, rows[i]["body"].ravel())),
                                object=name, n_points=e.shape[1], max_err=err,
                                first_step_over_tol="" if first is None else first, note=note,
                                evo_unstable=e_unstable, tv_unstable=tv_unstable, evo_steps=e_steps,
                                tv_steps=tv_steps))
    summary["err"] = worst[0] if worst[0] >= 0 else np.nan
    summary["worst"] = worst[1]
    if bad_oracle:
        summary["verdict"] = "ERROR"
    else:
        summary["verdict"] = "FAIL" if failed else "PASS"
    summary["note"] = "; ".join(notes)
    return summary, details


def compare_self(task: str, idx: list[int], rows: list[dict], evo: dict, evo_p: dict, tol: float,
                 details: list[dict]) -> dict:
    """EvoGym vs perturbed EvoGym (``--chaos-check``) for one world, compared like taichi_vox:
    dict(err, first, worst, flag_bad (row indices whose unstable flag / step changed), n_cmp,
    not_applied, partial (rows where part of the shift was below half an ulp)). Adds
    ``evo_self_*`` columns to this world's ``details`` rows."""
    ok = [i for i in idx if str(evo["status"][i]) == "ok" and str(evo_p["status"][i]) == "ok"]
    out = dict(err=np.nan, first=None, worst="", flag_bad=[], n_cmp=len(ok),
               failed_oracle=[i for i in idx if str(evo["status"][i]) == "ok" and str(evo_p["status"][i]) != "ok"],
               not_applied=[i for i in ok if not bool(evo_p["perturb_applied"][i])],
               partial=[i for i in ok if int(evo_p["perturb_moved"][i]) < int(evo_p["perturb_movable"][i])])
    worst = -1.0
    per: dict[tuple[str, str], tuple[float, int | None]] = {}
    for i in ok:
        a, b = oracle_objects(evo, i), oracle_objects(evo_p, i)
        sa, sb = int(evo["steps_simulated"][i]), int(evo_p["steps_simulated"][i])
        if bool(evo["unstable"][i]) != bool(evo_p["unstable"][i]) or sa != sb:
            out["flag_bad"].append(i)
        common = min(sa, sb) + 1
        for name, e in a.items():
            if name not in b:
                continue
            err, first, _ = compare_object(e[:common], b[name][:common], tol)
            per[(rows[i]["label"], name)] = (err, first)
            if first is not None and (out["first"] is None or first < out["first"]):
                out["first"] = first
            if err > worst:
                worst = err
                out["worst"] = f"{name} ({rows[i]['label']}" + (f", step {first}" if first is not None else "") + ")"
    out["err"] = worst if worst >= 0 else np.nan
    for d in details:
        err, first = per.get((d["body"], d["object"]), (np.nan, None))
        d["evo_self_max_err"] = err
        d["evo_self_first_step_over_tol"] = "" if first is None else first
    out["n_objects_over"] = sum(1 for err, _ in per.values() if err > tol)
    return out


def chaos_verdict(s: dict, tol: float, ratio: float, window: int) -> str:
    """FAIL -> "FAIL (chaotic: ...)" when EvoGym's own divergence under the perturbation is of the
    same order and timing as taichi_vox's (see the module docstring); else the verdict as is."""
    c = s["chaos"]
    if s["verdict"] != "FAIL" or c is None:
        return s["verdict"]
    if s["err"] > tol:  # points
        if not (c["err"] > tol and np.isfinite(c["err"]) and np.isfinite(s["err"])):
            return s["verdict"]
        if not (s["err"] / ratio <= c["err"] <= s["err"] * ratio):
            return s["verdict"]
        if s["first"] is None or c["first"] is None or abs(c["first"] - s["first"]) > window:
            return s["verdict"]
    if not set(s["flag_bad"]) <= set(c["flag_bad"]):  # unstable flags
        return s["verdict"]
    if c["err"] > tol:
        return f"FAIL (chaotic: EvoGym diverges from itself by {c['err']:.1e} at step {c['first']})"
    return f"FAIL (chaotic: EvoGym's unstable flag changes under the perturbation)"


def chaos_cell(s: dict, rows: list[dict], tol: float) -> str:
    c = s.get("chaos")
    if c is None:
        return "-"
    if np.isnan(c["err"]):
        return "?"
    cell = f"{c['err']:.2e}"
    if c["err"] > tol:
        cell += f" at {c['worst']}; over tol from step {c['first']} ({c['n_objects_over']} object-body pairs)"
    if c["flag_bad"]:
        cell += f"; unstable flag/step changes on {len(c['flag_bad'])}/{c['n_cmp']}"
    return cell


# ----------------------------------------------------------------------------- tables
def objects_cell(names: list[str]) -> str:
    if not names:
        return "?"
    shown = names if len(names) <= 5 else names[:4] + ["…"]
    return f"{len(names)}: " + ", ".join(shown)


def parity_table(summaries: list[dict], chaos: bool = False, rows=None, tol: float = 0.0) -> list[list[str]]:
    head = ["task", "objects", "bodies", "max point error", "worst object", "unstable agree"]
    head += ["EvoGym vs itself (perturbed)"] if chaos else []
    out = [head + ["verdict"]]
    for s in summaries:
        err = "-" if np.isnan(s["err"]) else f"{s['err']:.2e}"
        r = [s["task"], objects_cell(s["objects"]), str(s["n_bodies"]), err, s["worst"] or "-",
             f"{s['agree']}/{s['n_cmp']} ({s['n_unstable_evo']} unstable)"]
        r += [chaos_cell(s, rows, tol)] if chaos else []
        out.append(r + [s["verdict"]])
    return out


def oracle_table(tasks: list[str], by_task: dict, rows: list[dict], evo: dict) -> list[list[str]]:
    head = ["task", "objects", "points", "bodies", "ok / error / crash / timeout", "unstable (step)",
            "placements", "EvoGym s"]
    out = [head]
    for task in tasks:
        idx = by_task[task]
        st = [str(evo["status"][i]) for i in idx]
        ok = [i for i in idx if st[idx.index(i)] == "ok"]
        names = [str(x) for x in evo[f"object_names_{ok[0]}"]] if ok else []
        pts = "/".join(sorted({str(int(evo[f"object_n_points_{i}"].sum())) for i in ok})) or "?"
        unst = [f"{rows[i]['label']}@{int(evo['unstable_step'][i])}" for i in ok if bool(evo["unstable"][i])]
        plac = sorted({tuple(int(v) for v in evo["offsets"][i]) for i in ok if bool(evo["has_offsets"][i])})
        out.append([task, objects_cell(names), pts, str(len(idx)),
                    " / ".join(str(st.count(k)) for k in ("ok", "error", "crash", "timeout")),
                    ", ".join(unst) or "-", ", ".join(f"({a},{b})" for a, b in plac) or "-",
                    f"{np.nansum(evo['row_wall_s'][idx]):.1f}"])
    return out


def print_table(table: list[list[str]]) -> None:
    w = [max(len(r[j]) for r in table) for j in range(len(table[0]))]
    for k, r in enumerate(table):
        print("  ".join(c.ljust(w[j]) for j, c in enumerate(r)))
        if k == 0:
            print("  ".join("-" * w[j] for j in range(len(w))))


def markdown(title: str, meta: list[str], table: list[list[str]], notes: list[str]) -> str:
    esc = lambda c: c.replace("|", "\\|")  # noqa: E731
    lines = [f"# {title}", ""] + meta + [""]
    lines.append("| " + " | ".join(table[0]) + " |")
    lines.append("|" + "---|" * len(table[0]))
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in table[1:]]
    if notes:
        lines += ["", "Notes:", ""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--venv", default=DEFAULT_VENV, help=f"venv with evogym==2.0.0 (default {DEFAULT_VENV})")
    ap.add_argument("--tasks", default="all", help="all, or comma-separated task ids (default all)")
    ap.add_argument("--bodies", type=int, default=6, help="bodies per world: N-1 sampled + the biped (default 6)")
    ap.add_argument("--steps", type=int, default=50, help="env steps compared per body (default 50)")
    ap.add_argument("--seed", type=int, default=0, help="seed of bodies, actions and Python's random (default 0)")
    ap.add_argument("--tol", type=float, default=1e-6, help="max abs point error, simulation units (default 1e-6)")
    ap.add_argument("--workers", type=int, default=2, help="EvoGym child processes at a time (default 2)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per EvoGym rollout (default 120)")
    ap.add_argument("--custom-connections", action="store_true",
                    help="add the biped with one connection cut to every world")
    ap.add_argument("--no-probe", action="store_true",
                    help="leave out the 7x2 unstable probe body (fixed square wave) in every world")
    ap.add_argument("--oracle-only", action="store_true", help="run only EvoGym and tabulate its rollouts")
    ap.add_argument("--self-check", type=float, default=None, metavar="DELTA",
                    help="check the comparison without taichi_vox: replay EvoGym's traces shifted by DELTA "
                         "from step 10 (0: every world must pass with error 0; > tol: every world must fail)")
    ap.add_argument("--rerun-oracle", action="store_true", help="rerun EvoGym even if the cached result fits")
    ap.add_argument("--chaos-check", action="store_true",
                    help="also run EvoGym perturbed (every movable object moved by --chaos-delta in x after env "
                         "step --chaos-step) and compare it with itself: column 'EvoGym vs itself (perturbed)', "
                         "failing worlds whose failure EvoGym reproduces against itself marked chaotic")
    ap.add_argument("--chaos-delta", type=float, default=1e-15,
                    help="x shift of the chaos check, simulation units (default 1e-15)")
    ap.add_argument("--chaos-step", type=int, default=1,
                    help="env step after which the chaos check shifts (0: right after reset; default 1)")
    ap.add_argument("--chaos-ratio", type=float, default=10.0,
                    help="'same order': max errors within this factor of each other (default 10)")
    ap.add_argument("--chaos-window", type=int, default=5,
                    help="'same timing': first steps over tol at most this many env steps apart (default 5)")
    ap.add_argument("--out", default=str(OUT_DIR / "parity_worlds.md"), help="markdown table path")
    args = ap.parse_args(argv)
    if args.bodies < 1 or args.steps < 1:
        ap.error("--bodies and --steps must be >= 1")
    if args.chaos_check and (args.chaos_delta == 0 or not 0 <= args.chaos_step < args.steps):
        ap.error("--chaos-delta must be non-zero and 0 <= --chaos-step < --steps")

    py = venv_python(Path(args.venv))
    listed = venv_tasks(py)
    if tuple(listed) != BASELINE_ENV_NAMES:
        print(f"[parity_worlds] WARNING: the venv's BASELINE_ENV_NAMES differ from the copy here: {listed}")
    if args.tasks == "all":
        tasks = list(listed)
    else:
        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
        unknown = [t for t in tasks if t not in BASELINE_ENV_NAMES]
        if unknown:
            ap.error(f"unknown task(s) {unknown}; EvoGym's tasks: {', '.join(BASELINE_ENV_NAMES)}")

    job, rows = build_job(tasks, args.bodies, args.steps, args.seed, args.custom_connections, not args.no_probe)
    evo, res_path = run_oracle(py, job, max(1, args.workers), args.timeout, args.rerun_oracle, "parity_worlds")
    by_task: dict[str, list[int]] = {}
    for i, r in enumerate(rows):
        by_task.setdefault(r["task"], []).append(i)
    evo_p = None
    if args.chaos_check:
        n = len(rows)
        job_p = dict(job, perturb_dx=np.full(n, args.chaos_delta, dtype=np.float64),
                     perturb_step=np.full(n, args.chaos_step, dtype=np.int64))
        print(f"[parity_worlds] chaos check: EvoGym again, every movable object moved by {args.chaos_delta:g} in x "
              f"after env step {args.chaos_step}", flush=True)
        evo_p, _ = run_oracle(py, job_p, max(1, args.workers), args.timeout, args.rerun_oracle, "parity_worlds_chaos")

    meta = [f"EvoGym {evo['evogym_version']} via {args.venv}; {len(tasks)} worlds, {args.bodies - 1} sampled 5x5 "
            f"bodies + biped{' + biped-cut' if args.custom_connections else ''} per world driven by seeded uniform "
            f"[0.6, 1.6] multipliers{'' if args.no_probe else ', + the 7x2 unstable probe column under the fixed 0.6/1.6 square wave'}; "
            f"seed {args.seed}, {args.steps} env steps; EvoGym wall time "
            f"{float(evo['wall_s']):.1f} s with {int(evo['workers'])} worker(s)."]
    out_md = Path(args.out)
    out_md.parent.mkdir(parents=True, exist_ok=True)
    if args.oracle_only:
        table = oracle_table(tasks, by_task, rows, evo)
        notes = [f"{rows[i]['task']} {rows[i]['label']}: {evo['status'][i]}: {evo['message'][i]}"
                 + (" (optional body, skipped)" if skipped(rows[i], evo, i) else "")
                 for i in range(len(rows)) if str(evo["status"][i]) != "ok"]
        failures = [i for i in range(len(rows)) if str(evo["status"][i]) != "ok" and not skipped(rows[i], evo, i)]
        print()
        print_table(table)
        for n in notes:
            print("  " + n)
        out_md.write_text(markdown("EvoGym 2.0.0 task worlds: reference rollouts", meta, table, notes))
        print(f"\n[parity_worlds] wrote {out_md}")
        return 0 if not failures else 1

    global SELF_CHECK
    SELF_CHECK = args.self_check
    if SELF_CHECK is not None:
        print(f"[parity_worlds] SELF-CHECK: EvoGym's traces shifted by {SELF_CHECK:g} stand in for taichi_vox")
        meta.append("")
        meta.append(f"**Self-check**: EvoGym's own traces shifted by {SELF_CHECK:g} from step 10 stand in for "
                    "taichi_vox (tests the comparison, not the port).")
    else:
        try:
            from taichi_vox.evaluation import rollout_points  # noqa: F401
        except Exception as exc:
            print(f"[parity_worlds] taichi_vox.evaluation.rollout_points is not importable ({type(exc).__name__}: "
                  f"{exc}); every world is ERROR. EvoGym's result is cached: rerun this command once it exists, "
                  "or use --oracle-only / --self-check 0.", flush=True)
    summaries, details = [], []
    t0 = time.perf_counter()
    for task in tasks:
        print(f"[parity_worlds] taichi_vox: {task} ...", flush=True)
        s, d = compare_world(task, by_task[task], rows, evo, args.tol)
        if evo_p is not None:
            s["chaos"] = compare_self(task, by_task[task], rows, evo, evo_p, args.tol, d)
            s["verdict"] = chaos_verdict(s, args.tol, args.chaos_ratio, args.chaos_window)
            c, extra = s["chaos"], []
            if c["failed_oracle"]:
                extra.append("perturbed EvoGym did not finish " + ", ".join(
                    f"{rows[i]['label']} ({evo_p['status'][i]}: {evo_p['message'][i]})" for i in c["failed_oracle"]))
            if c["not_applied"]:
                extra.append("no perturbation (ended before the chaos step) on "
                             + ", ".join(rows[i]["label"] for i in c["not_applied"]))
            if c["partial"]:
                extra.append("the shift rounded away on part of the movable points ("
                             + ", ".join(f"{rows[i]['label']} {int(evo_p['perturb_moved'][i])}/"
                                         f"{int(evo_p['perturb_movable'][i])}" for i in c["partial"]) + " moved)")
            if extra:
                s["note"] = "; ".join(([s["note"]] if s["note"] else []) + ["chaos check: " + "; ".join(extra)])
        summaries.append(s)
        details += d
    tv_wall = time.perf_counter() - t0
    meta[0] += f" taichi_vox (cpu, f64) {tv_wall:.1f} s in all (compiles included). Tolerance {args.tol:g}."
    table = parity_table(summaries, evo_p is not None, rows, args.tol)
    notes = [f"{s['task']}: {s['note']}" for s in summaries if s["note"]]
    if evo_p is not None:
        n_chaotic = sum(s["verdict"].startswith("FAIL (chaotic") for s in summaries)
        n_self = sum(1 for s in summaries if s["chaos"] and s["chaos"]["err"] > args.tol)
        meta += ["", f"**EvoGym vs itself (perturbed)** (`--chaos-check`): EvoGym run a second time on the same job, "
                 f"with every movable object (no fixed voxel; the robot included) moved by {args.chaos_delta:g} "
                 f"(simulation units) in x right after env step {args.chaos_step} by the simulator's own "
                 "`Sim.translate_object`, then compared with the unperturbed EvoGym run exactly as taichi_vox is "
                 f"(every object, every body, the same {args.steps} steps, tolerance {args.tol:g}): the largest "
                 "point error, the first env step over the tolerance and the object / body where it is largest. "
                 "It measures how far EvoGym itself moves when its state changes by about one rounding error, "
                 "which is all a different summation order (taichi_vox's sweep-ordered contact pairs vs EvoGym's bounding-box-tree "
                 "pair order) changes. A failing world is marked `FAIL (chaotic: ...)` when EvoGym's own "
                 f"divergence is of the same order (max errors within {args.chaos_ratio:g}x) and timing (first "
                 f"steps over the tolerance within {args.chaos_window} env steps) as taichi_vox's, i.e. when the "
                 "failure is what discontinuous contact does to any two runs that differ by rounding, not evidence "
                 "of a modelling error; a plain FAIL is not explained that way. The shift is applied after step "
                 f"{args.chaos_step}, not at reset, because EvoGym's grid placement makes corners meet corners, "
                 "edges and the ground's top exactly at reset, and any shift there (1e-15 included) changes the "
                 "contact set on the first substep (with `--chaos-step 0`, 29 of the 32 worlds of the default job "
                 "diverge beyond the tolerance from step 1 on, Walker-v0 included). A passing world can still "
                 "diverge from itself (the shift moves every movable object against the fixed terrain at once, "
                 "a coarser change than rounding spread over the state); that never changes a PASS. "
                 f"{n_self} of {len(summaries)} worlds diverge from themselves beyond the tolerance; "
                 f"{n_chaotic} failing world(s) marked chaotic."]
    print()
    print_table(table)
    for n in notes:
        print("  " + n)
    out_md.write_text(markdown(f"taichi_vox vs EvoGym 2.0.0: every object's points in every task world",
                               meta, table, notes))
    if details:
        with open(out_md.with_name("parity_worlds_bodies.csv"), "w", newline="") as f:
            wr = csv.DictWriter(f, fieldnames=list(details[0]))
            wr.writeheader()
            wr.writerows(details)
    n_pass = sum(s["verdict"] == "PASS" for s in summaries)
    print(f"\n[parity_worlds] {n_pass}/{len(summaries)} worlds pass; wrote {out_md}")
    return 0 if n_pass == len(summaries) else 1


if __name__ == "__main__":
    sys.exit(main())
