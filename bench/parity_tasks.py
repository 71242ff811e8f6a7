"""Task-level parity of taichi_vox's gymnasium envs against EvoGym 2.0.0's own gymnasium envs.

Run with the project's Python::

    python bench/parity_tasks.py [--venv /work/evogym_venv] [--tasks all|present|A,B] [--bodies 6]
                                 [--steps 50] [--seed 0] [--tol 1e-6] [--range-seeds 8]
                                 [--draws 4] [--range-slack 0.05] [--workers 2] [--timeout 120] [--rerun-oracle]
                                 [--out bench/out/parity_tasks.md]

Per task of EvoGym's ``BASELINE_ENV_NAMES``: ``--bodies`` - 1 sampled 5x5 bodies and the hand-made
5x5 biped, the same bodies as ``bench/parity_worlds.py`` (its sampler and seeds), each run twice:

* **first ``--steps`` env steps** (default 50) under seeded uniform [0.6, 1.6] multipliers (one per
  actuator and env step, ``parity_worlds.body_actions``): every observation (the reset one included)
  and every reward within ``--tol`` (max abs error), and the same termination step (or both not
  terminated in ``--steps``);
* **whole episodes** (until terminated or truncated at the task's episode limit) under the fixed
  0.6 / 1.6 pattern (0.6 for env steps 0-4, 1.6 for 5-9, ...): the returns and the lengths.
  Pooled over every (deterministic task, body) pair: Spearman's rho of the returns >= 0.95 and
  equal episode lengths for >= 90 % of the pairs.

Catcher-v0 and BidirectionalWalker-v0 draw from Python's global ``random`` in EvoGym, from the
env's own seeded generator in taichi_vox, so they are not compared step by step: the random run
only has to run (observation size as EvoGym's, finite values), and every body's whole-episode
return (fixed pattern) has to lie in EvoGym's range over the same bodies (min..max over all bodies
and ``--range-seeds`` EvoGym seeds; ``random.seed(s)`` and ``reset(seed=s)``, s = 0, 1, ...).
taichi_vox runs each body in ``--draws`` environments of the one batch (each its own draw of the
env's generator); the first environment's return is the one checked against the range, widened
on each side by ``--range-slack`` (default 0.05) times its span: a body whose worst case EvoGym
attains (e.g. walking away from every BidirectionalWalker-v0 goal for the whole episode, return
-|displacement|) sits on the range's edge, and a whole episode's displacement differs between
the two simulators by what any 1000-step rollout of contact dynamics does (see the whole-episode
returns of the deterministic tasks); the strict count is printed too. And where EvoGym's return
of some body varies with the seed, taichi_vox's must vary over the environments of some body
(else its draws change nothing: FAIL).

EvoGym runs in the venv through ``bench/evogym_task_oracle.py`` (``gymnasium.make(task,
body=...)``, one child process per rollout, ``--workers`` at a time, each killed after
``--timeout`` s). Its results are cached per task under ``bench/out/parity_tasks_<task>_<digest>.npz``
(digest of the task's rollouts - bodies, actions, seeds - and the oracle's source), only what the
comparison reads (observations of the short runs; rewards and flags); a later run reuses them
(``--rerun-oracle`` forces a new run), so EvoGym runs once for every task, present in taichi_vox
or not.

taichi_vox runs every body of a task as ONE batch: ``gymnasium.make_vec("taichi_vox/<task>",
num_envs=len(bodies), vectorization_mode="vector_entry_point", bodies=[...], arch="cpu",
precision="f64")``, ``reset(seed=--seed)``, padded actions (padded columns 1.0), and compares only
the entries ``infos["observation_mask"]`` marks valid (their count must be EvoGym's observation
size, the padded entries 0, ``infos["action_mask"]``'s count EvoGym's actuator count). An
environment is read until its first terminated/truncated step (autoreset afterwards is ignored).

A deterministic task FAILs when any body misses the short-run criteria; it is marked
``FAIL (sensing ties)`` when every miss is of one kind: a task with EvoGym's floor / ceiling
sensing, rewards and termination equal, and the observation over the tolerance only at steps
where EvoGym's robot COM (voxel units, from the oracle's recorded points) lies within 1e-9 voxel
of a half-integer in x or of an integer in y. There ``get_floor_obs`` / ``get_ceil_obs`` put
their bin edges (com_x + i +- 0.5) exactly on the terrain's points (integer x) and compare
strictly, so EvoGym's own value changes under a 1e-9 voxel shift of the COM and a rounding-level
difference of the COM (taichi_vox keeps simulation units, 0.1 per voxel) picks the other side.
It is still a FAIL: the criteria are not met.

Tasks not in ``taichi_vox.envs.tasks.registry.TASKS`` are "not implemented" rows. The table is
printed and written as markdown to ``--out``, per-body results to ``parity_tasks_bodies.csv`` next
to it. Exit code 0 only if every selected task passes (not implemented counts as not passing) and
the pooled episode criteria hold.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import inspect
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

warnings.filterwarnings("ignore", message=".*is out of date.*")

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:  # this checkout's taichi_vox, not whichever one is installed
    sys.path.insert(0, str(ROOT))
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from evogym_task_oracle import rollout as oracle_rollout, write_job  # noqa: E402  (numpy only)
from parity_worlds import (  # noqa: E402  (numpy only: the bodies and actions of parity_worlds)
    ACTION_HI, ACTION_LO, BASELINE_ENV_NAMES, body_actions, markdown, print_table, venv_python, world_bodies,
)

ORACLE = HERE / "evogym_task_oracle.py"
OUT_DIR = HERE / "out"
DEFAULT_VENV = os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv")
RANDOM_TASKS = ("Catcher-v0", "BidirectionalWalker-v0")  # draw from Python's random in EvoGym
EPISODE_CAP = 1000  # actions given per whole-episode row (EvoGym's TimeLimit ends it at the task's limit)
RHO_MIN, LEN_FRAC_MIN = 0.95, 0.90
CACHE_VERSION = "parity_tasks cache v2"  # what slim() keeps
# tasks whose observation holds EvoGym's floor / ceiling sensing (get_floor_obs / get_ceil_obs)
SENSING_TASKS = ("Climber-v0", "Climber-v1", "Climber-v2", "UpStepper-v0", "DownStepper-v0", "ObstacleTraverser-v0",
                 "ObstacleTraverser-v1", "Hurdler-v0", "PlatformJumper-v0", "GapJumper-v0", "Traverser-v0",
                 "CaveCrawler-v0", "Jumper-v0")
TIE_EPS = 1e-9  # voxels: a robot COM this close to a sensing bin edge is a tie (see tie_note)
KEEP_SCALARS = ("steps_done", "n_actuators", "obs_dim", "max_episode_steps", "status", "message", "row_wall_s")


def log(msg: str) -> None:
    print(f"[parity_tasks] {msg}", flush=True)


# ----------------------------------------------------------------------------- rollouts
def fixed_pattern(steps: int, n_act: int) -> np.ndarray:
    """0.6 for env steps 0-4, 1.6 for 5-9, ... (every actuator alike)."""
    wave = np.where((np.arange(steps) // 5) % 2 == 0, ACTION_LO, ACTION_HI)
    return np.repeat(wave[:, None], n_act, axis=1)


def task_rows(task: str, n_bodies: int, steps: int, seed: int, range_seeds: int) -> list[dict]:
    """The rollouts of one task: per body a short random run ('rand') and a whole episode ('ep');
    on a random task the whole episode once per EvoGym seed ('ep' with seed s)."""
    ti = BASELINE_ENV_NAMES.index(task)
    rows = []
    for bi, d in enumerate(world_bodies(ti, n_bodies, seed, False, False)):
        n_act = int(np.isin(d["body"], (3, 4)).sum())
        base = dict(task=task, body=d["body"], label=d["label"], body_index=bi, n_act=n_act)
        py_seed = seed * 100_000 + ti * 100 + bi
        rows.append(dict(base, kind="rand", seed=py_seed, steps=steps,
                         actions=body_actions("random", seed, ti, bi, steps, n_act)))
        ep_seeds = list(range(range_seeds)) if task in RANDOM_TASKS else [py_seed]
        for s in ep_seeds:
            rows.append(dict(base, kind="ep", seed=s, steps=EPISODE_CAP, actions=fixed_pattern(EPISODE_CAP, n_act)))
    return rows


def rows_digest(rows: list[dict]) -> str:
    h = hashlib.sha256()
    for r in rows:
        h.update(f"{r['task']}|{r['label']}|{r['kind']}|{r['seed']}|{r['steps']}|".encode())
        for a in (np.ascontiguousarray(r["body"], dtype=np.int64), np.ascontiguousarray(r["actions"], dtype=np.float64)):
            h.update(f"{a.shape}|".encode())
            h.update(a.tobytes())
    h.update(CACHE_VERSION.encode())
    h.update(inspect.getsource(oracle_rollout).encode())  # a changed rollout invalidates the cached result
    return h.hexdigest()


def cache_path(task: str, digest: str) -> Path:
    return OUT_DIR / f"parity_tasks_{task}_{digest[:12]}.npz"


def slim(res: dict, i: int, kind: str) -> dict:
    """What the comparison reads of row i of an oracle result (no point states)."""
    out = {k: res[k][i] for k in KEEP_SCALARS if k in res}
    if str(res["status"][i]) == "ok":
        for k in ("reward", "terminated", "truncated", "unstable", "offsets", "goals"):
            out[k] = res[f"{k}_{i}"]
        if kind == "rand":
            out["obs"] = res[f"obs_{i}"]
            names = [str(n) for n in res[f"object_names_{i}"]]
            counts = np.asarray(res[f"object_n_points_{i}"], dtype=np.int64)
            k = names.index("robot")
            lo = int(counts[:k].sum())
            # the robot's COM in EvoSim's voxel units (the oracle records simulation units, 0.1 per voxel)
            out["com"] = res[f"pos_{i}"][:, lo:lo + int(counts[k])].mean(axis=1) / 0.1
    return out


def run_oracle(py: Path, rows_by_task: dict[str, list[dict]], workers: int, timeout: float,
               rerun: bool) -> dict[str, list[dict]]:
    """EvoGym's per-row results for every task, from the cache where the task's rollouts and the
    oracle are unchanged, else from one oracle run over every missing task."""
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    results, missing = {}, []
    for task, rows in rows_by_task.items():
        digest = rows_digest(rows)
        path = cache_path(task, digest)
        if not rerun and path.exists():
            with np.load(path, allow_pickle=False) as z:
                if str(z["digest"]) == digest:
                    results[task] = [{k[len(f"r{i}_"):]: z[k] for k in z.files if k.startswith(f"r{i}_")}
                                     for i in range(len(rows))]
                    continue
        missing.append(task)
    if results:
        log(f"reusing EvoGym's cached results for {len(results)} task(s) (--rerun-oracle to redo)")
    if not missing:
        return results
    flat = [(t, j, r) for t in missing for j, r in enumerate(rows_by_task[t])]
    log(f"EvoGym: {len(flat)} rollouts of {len(missing)} task(s) with {workers} worker(s), timeout {timeout:g} s ...")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="parity_tasks_") as tmp:
        job, res_path = os.path.join(tmp, "job.npz"), os.path.join(tmp, "evogym.npz")
        write_job(job, [dict(task=t, body=r["body"], steps=r["steps"], actions=r["actions"], seed=r["seed"],
                             label=f"{r['kind']}/{r['label']}") for t, _, r in flat])
        proc = subprocess.run([str(py), str(ORACLE), job, res_path, "--workers", str(workers), "--timeout",
                               str(timeout), "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if not os.path.exists(res_path):
            raise SystemExit(f"[parity_tasks] evogym_task_oracle failed ({proc.returncode}):\n{proc.stderr}")
        for line in proc.stderr.strip().splitlines():
            log(line)
        with np.load(res_path, allow_pickle=False) as z:
            res = {k: z[k] for k in z.files}
    version = str(res.get("evogym_version", "unknown"))
    for task in missing:
        recs = [slim(res, k, r["kind"]) for k, (t, _, r) in enumerate(flat) if t == task]
        results[task] = recs
        digest = rows_digest(rows_by_task[task])
        arrays = {f"r{i}_{k}": np.asarray(v) for i, rec in enumerate(recs) for k, v in rec.items()}
        arrays.update(digest=np.array(digest), evogym_version=np.array(version),
                      recorded=np.array(time.strftime("%Y-%m-%d %H:%M:%S")))
        path = cache_path(task, digest)
        np.savez_compressed(str(path) + ".tmp.npz", **arrays)
        os.replace(str(path) + ".tmp.npz", path)
    log(f"EvoGym done in {time.perf_counter() - t0:.1f} s; cached as bench/out/parity_tasks_<task>_<digest>.npz")
    return results


# ----------------------------------------------------------------------------- taichi_vox
def implemented_tasks() -> tuple[set[str], str]:
    try:
        import taichi_vox  # noqa: F401  (registers taichi_vox/<id>)
        from taichi_vox.envs.tasks.registry import TASKS
    except Exception as exc:
        return set(), f"{type(exc).__name__}: {exc}"
    return set(TASKS), ""


def taichi_vox_batch(task: str, rows: list[dict], seed: int, max_steps: int) -> dict:
    """Run every row (one body each) of one task as ONE make_vec batch until each environment has
    ended once (or ``max_steps``): per row obs (T+1, valid entries), rewards, flags; plus checks of
    the masks. The only place that touches taichi_vox's gymnasium API."""
    import gymnasium

    gymnasium.logger.min_level = gymnasium.logger.ERROR  # "Carrier-v0 is out of date" and the like
    N = len(rows)
    env = gymnasium.make_vec(f"taichi_vox/{task}", num_envs=N, vectorization_mode="vector_entry_point",
                             bodies=[r["body"] for r in rows], arch="cpu", precision="f64")
    try:
        limit = int(getattr(env, "max_episode_steps", -1))
        A = env.action_space.shape[1]
        obs, info = env.reset(seed=seed)
        obs, mask = np.asarray(obs, dtype=np.float64), np.asarray(info["observation_mask"], dtype=bool)
        amask = np.asarray(info["action_mask"], dtype=bool)
        recs = [dict(obs=[obs[i][mask[i]]], reward=[], terminated=[], truncated=[], n_valid=int(mask[i].sum()),
                     n_act_mask=int(amask[i].sum()), pad_nonzero=bool(np.any(obs[i][~mask[i]] != 0)))
                for i in range(N)]
        done = np.zeros(N, dtype=bool)
        t0 = time.perf_counter()
        steps = 0
        for k in range(max_steps):
            a = np.ones((N, A))
            for i, r in enumerate(rows):
                if k < len(r["actions"]):
                    a[i, :r["n_act"]] = r["actions"][k]
            obs, rew, term, trunc, info = env.step(a)
            steps += 1
            obs, mask = np.asarray(obs, dtype=np.float64), np.asarray(info["observation_mask"], dtype=bool)
            rew, term, trunc = np.asarray(rew), np.asarray(term), np.asarray(trunc)
            for i in np.nonzero(~done)[0]:
                rec = recs[i]
                rec["obs"].append(obs[i][mask[i]])
                rec["pad_nonzero"] |= bool(np.any(obs[i][~mask[i]] != 0))
                rec["reward"].append(float(rew[i]))
                rec["terminated"].append(bool(term[i]))
                rec["truncated"].append(bool(trunc[i]))
                if term[i] or trunc[i] or k + 1 >= len(rows[i]["actions"]):
                    done[i] = True
            if done.all():
                break
        wall = time.perf_counter() - t0
    finally:
        env.close()
    for rec in recs:
        sizes = {len(o) for o in rec["obs"]}
        rec["obs"] = np.array(rec["obs"]) if len(sizes) == 1 else None  # None: valid count changed
        rec["obs_sizes"] = sorted(sizes)
        for k in ("reward", "terminated", "truncated"):
            rec[k] = np.array(rec[k])
        rec["max_episode_steps"] = limit
    return dict(recs=recs, limit=limit, steps=steps, wall=wall)


# ----------------------------------------------------------------------------- comparison
def end_step(term: np.ndarray, trunc: np.ndarray | None = None) -> int | None:
    """1-based env step of the first terminated (or truncated) flag, None when there is none."""
    flags = np.asarray(term, dtype=bool) if trunc is None else (np.asarray(term, bool) | np.asarray(trunc, bool))
    idx = np.nonzero(flags)[0]
    return int(idx[0]) + 1 if len(idx) else None


def abserr(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| elementwise; inf where exactly one is NaN / non-finite."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    d = np.abs(a - b)
    d[~np.isfinite(a) | ~np.isfinite(b)] = np.inf
    d[np.isnan(a) & np.isnan(b)] = 0.0
    return d


def compare_short(row: dict, evo: dict, tv: dict, tol: float) -> dict:
    """The random-action run of one body: obs/reward errors over the common steps, termination."""
    out = dict(obs_err=np.nan, rew_err=np.nan, first_obs=None, worst_entry=None, term_evo=None, term_tv=None,
               notes=[])
    e_obs = np.asarray(evo["obs"], dtype=np.float64)
    out["term_evo"] = end_step(evo["terminated"])
    out["term_tv"] = end_step(tv["terminated"])
    if end_step(tv["truncated"]) is not None and out["term_tv"] is None:
        out["notes"].append(f"taichi_vox truncated at step {end_step(tv['truncated'])}")
    if tv["obs"] is None:
        out["notes"].append(f"observation mask changes size within the episode: {tv['obs_sizes']}")
        out["obs_err"] = np.inf
    elif tv["obs"].shape[1] != e_obs.shape[1]:
        out["notes"].append(f"observation size {tv['obs'].shape[1]} (mask) vs EvoGym {e_obs.shape[1]}")
        out["obs_err"] = np.inf
    else:
        T = min(len(e_obs), len(tv["obs"]))  # reset + the steps both ran
        d = abserr(e_obs[:T], tv["obs"][:T])
        per_step = d.max(axis=1)
        out["obs_err"] = float(per_step.max())
        over = np.nonzero(per_step > tol)[0]
        if len(over):
            out["first_obs"] = int(over[0])
            out["worst_entry"] = int(np.argmax(d[over[0]]))
            out["over_steps"] = [int(k) for k in over]
            out["over_entries"] = sorted({int(j) for k in over for j in np.nonzero(d[k] > tol)[0]})
            out["ties"] = tie_steps(evo.get("com"), over) if "com" in evo else None
    T = min(len(evo["reward"]), len(tv["reward"]))
    out["rew_err"] = float(abserr(evo["reward"][:T], tv["reward"][:T]).max()) if T else 0.0
    if tv["pad_nonzero"]:
        out["notes"].append("padded observation entries not 0")
    return out


def tie_steps(com, steps) -> list[int] | None:
    """The steps (of ``steps``) at which EvoGym's robot COM (voxel units) sits on a sensing tie:
    x within TIE_EPS of a half-integer (get_floor_obs / get_ceil_obs put their bin edges and the
    window's ends at com_x + i +- 0.5 and compare the terrain's points, at integer x, strictly) or
    y within TIE_EPS of an integer (the terrain points below / above com_y, strictly)."""
    if com is None:
        return None
    com = np.asarray(com, dtype=np.float64)
    out = []
    for k in steps:
        x, y = com[k]
        if abs((x - 0.5) - np.round(x - 0.5)) < TIE_EPS or abs(y - np.round(y)) < TIE_EPS:
            out.append(int(k))
    return out


def ranges(ix: list[int]) -> str:
    """[3, 4, 5, 9] -> '3-5, 9'."""
    out, start = [], None
    for a, b in zip(ix, ix[1:] + [None]):
        start = a if start is None else start
        if b != a + 1:
            out.append(f"{start}" if start == a else f"{start}-{a}")
            start = None
    return ", ".join(out)


def spearman(x, y) -> float:
    """Spearman's rho (average ranks for ties)."""
    def ranks(v):
        v = np.asarray(v, dtype=np.float64)
        order = np.argsort(v, kind="mergesort")
        r = np.empty(len(v))
        r[order] = np.arange(len(v), dtype=np.float64)
        for val in np.unique(v):  # average ties
            m = v == val
            if m.sum() > 1:
                r[m] = r[m].mean()
        return r
    if len(x) < 2:
        return np.nan
    rx, ry = ranks(x), ranks(y)
    if rx.std() == 0 or ry.std() == 0:
        return np.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def fmt(v: float, spec: str = ".2e") -> str:
    return "-" if v is None or (isinstance(v, float) and np.isnan(v)) else format(v, spec)


def run_task(task: str, rows: list[dict], evo: list[dict], args, implemented: set[str]) -> tuple[dict, list[dict]]:
    """One task's table row (dict) and per-body detail rows."""
    random_task = task in RANDOM_TASKS
    s = dict(task=task, kind="random" if random_task else "deterministic", n_bodies=len({r["label"] for r in rows}),
             verdict="ERROR", notes=[], pairs=[], obs_err=np.nan, rew_err=np.nan, term_agree=0, term_n=0,
             len_agree=0, len_n=0, ret_err=np.nan, obs_dim="?", tv_wall=np.nan, evo_range=None, in_range=0)
    bad = [f"{r['kind']}/{r['label']} seed {r['seed']}: EvoGym {evo[i]['status']}: {evo[i]['message']}"
           for i, r in enumerate(rows) if str(evo[i]["status"]) != "ok"]
    ok_dims = sorted({int(evo[i]["obs_dim"]) for i, r in enumerate(rows) if str(evo[i]["status"]) == "ok"})
    s["obs_dim"] = "/".join(map(str, ok_dims)) or "?"
    evo_limit = {int(evo[i]["max_episode_steps"]) for i in range(len(rows)) if str(evo[i]["status"]) == "ok"}
    if task not in implemented:
        s["verdict"] = "not implemented"
        s["notes"] += bad
        return s, []
    if bad:
        s["notes"] += bad
        return s, []
    short = [i for i, r in enumerate(rows) if r["kind"] == "rand"]
    if random_task:  # one taichi_vox episode per body; EvoGym: one per body and seed
        ep = [next(i for i, r in enumerate(rows) if r["kind"] == "ep" and r["label"] == rows[j]["label"])
              for j in short]
    else:
        ep = [i for i, r in enumerate(rows) if r["kind"] == "ep"]
    details = []
    try:
        t0 = time.perf_counter()
        a = taichi_vox_batch(task, [rows[i] for i in short], args.seed, args.steps)
        copies = args.draws if random_task else 1  # a random task: every body several times (own draws)
        b = taichi_vox_batch(task, [rows[i] for i in ep] * copies, args.seed, EPISODE_CAP + 1)
        s["tv_wall"] = time.perf_counter() - t0
    except Exception as exc:
        s["notes"].append(f"taichi_vox: {type(exc).__name__}: {exc}")
        return s, details
    failed = False
    if evo_limit and b["limit"] not in evo_limit:
        failed = s["plain_fail"] = True
        s["notes"].append(f"episode limit {b['limit']} vs EvoGym {sorted(evo_limit)}")
    # --- the short random run
    for j, i in enumerate(short):
        tv, e, r = a["recs"][j], evo[i], rows[i]
        if tv["n_valid"] != int(e["obs_dim"]):
            failed = s["plain_fail"] = True
            s["notes"].append(f"{r['label']}: observation_mask marks {tv['n_valid']} entries, EvoGym's size is "
                              f"{int(e['obs_dim'])}")
        if tv["n_act_mask"] != int(e["n_actuators"]):
            failed = s["plain_fail"] = True
            s["notes"].append(f"{r['label']}: action_mask marks {tv['n_act_mask']} actuators, EvoGym has "
                              f"{int(e['n_actuators'])}")
        if random_task:
            if tv["obs"] is None or not np.isfinite(tv["obs"]).all() or not np.isfinite(tv["reward"]).all():
                failed = True
                s["notes"].append(f"{r['label']}: non-finite observation or reward in the random run")
            continue
        c = compare_short(r, e, tv, args.tol)
        s["obs_err"] = np.nanmax([s["obs_err"], c["obs_err"]])
        s["rew_err"] = np.nanmax([s["rew_err"], c["rew_err"]])
        term_ok = c["term_evo"] == c["term_tv"]
        s["term_agree"] += int(term_ok)
        s["term_n"] += 1
        body_fail = not (c["obs_err"] <= args.tol and c["rew_err"] <= args.tol and term_ok) or bool(c["notes"])
        failed |= body_fail
        # a tie: only the observation differs, on a sensing task, and only at steps where EvoGym's COM
        # sits on a sensing bin edge (EvoGym's own value flips for a 1e-9 voxel shift there)
        tie = (body_fail and task in SENSING_TASKS and c["rew_err"] <= args.tol and term_ok and not c["notes"]
               and c.get("ties") is not None and c["ties"] == c.get("over_steps"))
        if body_fail and not tie:
            s["plain_fail"] = True
        if body_fail:
            msg = f"{r['label']}: obs {fmt(c['obs_err'])}"
            if c["first_obs"] is not None:
                msg += (f" (over tol at steps {ranges(c['over_steps'])}, entries {ranges(c['over_entries'])} of "
                        f"{len(e['obs'][0])}; worst entry {c['worst_entry']} at step {c['first_obs']})")
                if c.get("ties") is not None:
                    msg += (f"; EvoGym's robot COM on a sensing tie (x within {TIE_EPS:g} voxel of a half-integer "
                            f"or y of an integer) at {len(c['ties'])}/{len(c['over_steps'])} of those steps")
            msg += f", reward {fmt(c['rew_err'])}, terminated at {c['term_evo']} (EvoGym) / {c['term_tv']} (taichi_vox)"
            s["notes"].append("; ".join([msg] + c["notes"]))
        details.append(dict(task=task, body=r["label"], cells="".join(map(str, r["body"].ravel())), run="random",
                            steps_evo=int(e["steps_done"]), steps_tv=len(tv["reward"]), obs_err=c["obs_err"],
                            rew_err=c["rew_err"], first_obs_over_tol="" if c["first_obs"] is None else c["first_obs"],
                            term_evo=c["term_evo"] or "", term_tv=c["term_tv"] or "", return_evo="", return_tv=""))
    # --- whole episodes, fixed pattern
    if random_task:
        e_ret = {}
        for i, r in enumerate(rows):
            if r["kind"] == "ep":
                e_ret.setdefault(r["label"], []).append(float(np.sum(evo[i]["reward"])))
        allv = [v for vs in e_ret.values() for v in vs]
        lo, hi = min(allv), max(allv)
        slack = args.range_slack * (hi - lo)
        s["evo_range"] = (lo, hi)
        per_body_in, strict_in, all_in, n_all = 0, 0, 0, 0
        evo_varies, tv_varies = [], []
        for j, i in enumerate(ep):
            r = rows[i]
            Rs = np.array([float(np.sum(b["recs"][c * len(ep) + j]["reward"])) for c in range(copies)])
            R = Rs[0]  # the body's first environment: one draw of taichi_vox's own generator
            inside = bool(np.isfinite(R)) and lo - slack <= R <= hi + slack
            s["in_range"] += int(inside)
            strict_in += int(lo <= R <= hi)
            all_in += int(np.sum((Rs >= lo - slack) & (Rs <= hi + slack)))
            n_all += len(Rs)
            e_lo, e_hi = min(e_ret[r["label"]]), max(e_ret[r["label"]])
            per_body_in += int(e_lo <= R <= e_hi)
            failed |= not inside
            if not inside:
                s["notes"].append(f"{r['label']}: return {R:.4f} outside EvoGym's {lo:.4f}..{hi:.4f} "
                                  f"(+- {args.range_slack:g} x span)")
            elif not lo <= R <= hi:
                s["notes"].append(f"{r['label']}: return {R:.4f} just outside EvoGym's {lo:.4f}..{hi:.4f}, "
                                  f"inside with the {args.range_slack:g} x span slack")
            if e_hi - e_lo > 1e-9:
                evo_varies.append(r["label"])
                if np.ptp(Rs) > 1e-12:
                    tv_varies.append(r["label"])
            details.append(dict(task=task, body=r["label"], cells="".join(map(str, r["body"].ravel())),
                                run="episode", steps_evo="", steps_tv=len(b["recs"][j]["reward"]), obs_err="",
                                rew_err="", first_obs_over_tol="", term_evo="", term_tv="",
                                return_evo=f"{e_lo:.6g}..{e_hi:.6g}",
                                return_tv=" ".join(f"{v:.6g}" for v in Rs)))
        if copies > 1 and evo_varies and not tv_varies:
            failed = True
            s["notes"].append(f"EvoGym's return varies with the seed on {len(evo_varies)} bodies, taichi_vox's is the "
                              f"same in all {copies} environments of every body (its draws change nothing?)")
        s["notes"].append(f"information: strictly inside EvoGym's pooled range {strict_in}/{len(ep)}; inside their "
                          f"own body's EvoGym range over {len(next(iter(e_ret.values())))} seeds {per_body_in}/"
                          f"{len(ep)}; all {copies} environments per body: {all_in}/{n_all} in range; returns vary "
                          f"over the environments on {len(tv_varies)}/{len(evo_varies)} bodies whose EvoGym return "
                          "varies over the seeds")
        s["verdict"] = "FAIL" if failed else f"PASS (runs, in range +- {args.range_slack:g} x span)"
        return s, details
    errs = []
    for j, i in enumerate(ep):
        r, e, tv = rows[i], evo[i], b["recs"][j]
        Re, Rt = float(np.sum(e["reward"])), float(np.sum(tv["reward"]))
        Le, Lt = int(e["steps_done"]), len(tv["reward"])
        s["len_agree"] += int(Le == Lt)
        s["len_n"] += 1
        errs.append(abs(Re - Rt))
        s["pairs"].append((Re, Rt, Le, Lt))
        details.append(dict(task=task, body=r["label"], cells="".join(map(str, r["body"].ravel())), run="episode",
                            steps_evo=Le, steps_tv=Lt, obs_err="", rew_err="", first_obs_over_tol="",
                            term_evo=end_step(e["terminated"]) or "", term_tv=end_step(tv["terminated"]) or "",
                            return_evo=Re, return_tv=Rt))
    s["ret_err"] = max(errs) if errs else np.nan
    s["verdict"] = "FAIL" if failed else "PASS"
    if failed and not s.get("plain_fail"):
        s["verdict"] = "FAIL (sensing ties)"
    return s, details


# ----------------------------------------------------------------------------- tables
def task_table(summaries: list[dict], tol: float) -> list[list[str]]:
    head = ["task", "bodies", "obs size", "max obs err (short run)", "max reward err",
            "termination step agree", "episode lengths equal", "episode returns", "verdict"]
    out = [head]
    for s in summaries:
        if s["verdict"] == "not implemented" or (s["verdict"] == "ERROR" and s["term_n"] == 0 and not s["pairs"]
                                                  and s["evo_range"] is None):
            out.append([s["task"], str(s["n_bodies"]), s["obs_dim"], "-", "-", "-", "-", "-", s["verdict"]])
            continue
        if s["kind"] == "random":
            lo, hi = s["evo_range"]
            out.append([s["task"], str(s["n_bodies"]), s["obs_dim"], "(random task)", "-", "-", "-",
                        f"{s['in_range']}/{s['n_bodies']} in EvoGym's {lo:.2f}..{hi:.2f}", s["verdict"]])
            continue
        ret = "-"
        if s["pairs"]:
            Re = np.array([p[0] for p in s["pairs"]])
            ret = f"max |dR| {s['ret_err']:.2e} (EvoGym {Re.min():.2f}..{Re.max():.2f})"
        out.append([s["task"], str(s["n_bodies"]), s["obs_dim"], fmt(s["obs_err"]), fmt(s["rew_err"]),
                    f"{s['term_agree']}/{s['term_n']}", f"{s['len_agree']}/{s['len_n']}", ret, s["verdict"]])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--venv", default=DEFAULT_VENV, help=f"venv with evogym==2.0.0 (default {DEFAULT_VENV})")
    ap.add_argument("--tasks", default="all",
                    help="all (EvoGym's 32), present (those in taichi_vox's registry), or comma-separated ids")
    ap.add_argument("--bodies", type=int, default=6, help="bodies per task: N-1 sampled + the biped (default 6)")
    ap.add_argument("--steps", type=int, default=50, help="env steps of the random-action run (default 50)")
    ap.add_argument("--seed", type=int, default=0, help="seed of bodies, actions and taichi_vox's reset (default 0)")
    ap.add_argument("--tol", type=float, default=1e-6, help="max abs error of observations and rewards (default 1e-6)")
    ap.add_argument("--range-seeds", type=int, default=8,
                    help="EvoGym seeds per body on Catcher-v0 / BidirectionalWalker-v0 (default 8)")
    ap.add_argument("--range-slack", type=float, default=0.05,
                    help="Catcher-v0 / BidirectionalWalker-v0: EvoGym's min..max widened by this fraction of its "
                         "span on each side (default 0.05; 0: strictly inside)")
    ap.add_argument("--draws", type=int, default=4,
                    help="taichi_vox environments per body on Catcher-v0 / BidirectionalWalker-v0 (own draws; "
                         "default 4): the first must score in EvoGym's range, and where EvoGym's return varies "
                         "with the seed theirs must vary too")
    ap.add_argument("--workers", type=int, default=2, help="EvoGym child processes at a time (default 2)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per EvoGym rollout (default 120)")
    ap.add_argument("--rerun-oracle", action="store_true", help="rerun EvoGym even where a cached result fits")
    ap.add_argument("--out", default=str(OUT_DIR / "parity_tasks.md"), help="markdown table path")
    args = ap.parse_args(argv)
    if min(args.bodies, args.steps, args.range_seeds, args.draws) < 1:
        ap.error("--bodies, --steps, --range-seeds and --draws must be >= 1")

    implemented, why = implemented_tasks()
    if why:
        log(f"taichi_vox's task registry is not importable ({why}): every task is 'not implemented'")
    if args.tasks == "all":
        tasks = list(BASELINE_ENV_NAMES)
    elif args.tasks == "present":
        tasks = [t for t in BASELINE_ENV_NAMES if t in implemented]
    else:
        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
        unknown = [t for t in tasks if t not in BASELINE_ENV_NAMES]
        if unknown:
            ap.error(f"unknown task(s) {unknown}; EvoGym's tasks: {', '.join(BASELINE_ENV_NAMES)}")
    if not tasks:
        ap.error("no task selected")
    py = venv_python(Path(args.venv))
    rows_by_task = {t: task_rows(t, args.bodies, args.steps, args.seed, args.range_seeds) for t in tasks}
    evo = run_oracle(py, rows_by_task, max(1, args.workers), args.timeout, args.rerun_oracle)

    summaries, details = [], []
    t0 = time.perf_counter()
    for task in tasks:
        if task in implemented:
            log(f"taichi_vox: {task} ...")
        s, d = run_task(task, rows_by_task[task], evo[task], args, implemented)
        summaries.append(s)
        details += d
    tv_wall = time.perf_counter() - t0

    # pooled episode criteria over the deterministic tasks that ran on both sides
    pairs = [p for s in summaries if s["kind"] == "deterministic" for p in s["pairs"]]
    n_tasks_pooled = sum(1 for s in summaries if s["kind"] == "deterministic" and s["pairs"])
    rho = spearman([p[0] for p in pairs], [p[1] for p in pairs]) if pairs else np.nan
    len_frac = float(np.mean([p[2] == p[3] for p in pairs])) if pairs else np.nan
    pooled_ok = bool(pairs) and rho >= RHO_MIN and len_frac >= LEN_FRAC_MIN
    counts = {}
    for s in summaries:
        key = "PASS" if s["verdict"].startswith("PASS") else s["verdict"]
        counts[key] = counts.get(key, 0) + 1

    table = task_table(summaries, args.tol)
    n_det = sum(1 for t in tasks if t not in RANDOM_TASKS)
    summary_lines = [
        f"**Pooled whole episodes** (fixed 0.6/1.6 pattern, {len(pairs)} (task, body) pairs of {n_tasks_pooled} "
        f"deterministic task(s) of the {n_det} selected): Spearman rho of the returns = {fmt(rho, '.4f')} "
        f"(needs >= {RHO_MIN}), equal episode lengths {sum(p[2] == p[3] for p in pairs)}/{len(pairs)} = "
        f"{fmt(len_frac * 100 if pairs else np.nan, '.1f')} % (needs >= {LEN_FRAC_MIN:.0%}): "
        f"{'PASS' if pooled_ok else 'FAIL'}.",
        "**Tasks**: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + f" of {len(tasks)} selected.",
    ]
    meta = [f"EvoGym 2.0.0 (its own gymnasium envs, via {args.venv}) vs taichi_vox "
            f"`gymnasium.make_vec(..., vectorization_mode=\"vector_entry_point\", bodies=[...], arch=\"cpu\", "
            f"precision=\"f64\")`, one batch per task and run. {args.bodies - 1} sampled 5x5 bodies + the biped per "
            f"task (bench/parity_worlds.py's bodies, seed {args.seed}); short run: {args.steps} env steps of seeded "
            f"uniform [0.6, 1.6] actions, observations (reset included) and rewards to {args.tol:g} (max abs error), "
            f"termination step; whole episodes: fixed 0.6/1.6 pattern (5 env steps each) to the task's limit. "
            f"Catcher-v0 / BidirectionalWalker-v0: run, and every body's return (first of its {args.draws} taichi_vox "
            f"environments, own draws) inside EvoGym's min..max over all bodies x {args.range_seeds} seeds (+- "
            f"{args.range_slack:g} x its span), and "
            f"varying over the {args.draws} environments of some body where EvoGym's varies over the seeds. taichi_vox wall time {tv_wall:.1f} s (compiles included).",
            ""] + summary_lines
    notes = [f"{s['task']}: {n}" for s in summaries for n in s["notes"]]
    print()
    print_table(table)
    print()
    for line in summary_lines:
        print(line.replace("**", ""))
    for n in notes:
        print("  " + n)
    out_md = Path(args.out)
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text(markdown("taichi_vox vs EvoGym 2.0.0: the tasks through gymnasium", meta, table, notes))
    if details:
        with open(out_md.with_name("parity_tasks_bodies.csv"), "w", newline="") as f:
            wr = csv.DictWriter(f, fieldnames=list(details[0]))
            wr.writeheader()
            wr.writerows(details)
    n_pass = counts.get("PASS", 0)
    log(f"{n_pass}/{len(tasks)} tasks pass; pooled episodes {'PASS' if pooled_ok else 'FAIL'}; wrote {out_md}")
    return 0 if n_pass == len(tasks) and (pooled_ok or n_det == 0) else 1


if __name__ == "__main__":
    sys.exit(main())
