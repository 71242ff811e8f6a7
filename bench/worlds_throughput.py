"""Throughput and memory per instance of taichi_vox in the largest EvoGym task worlds, next to
EvoGym 2.0.0 on the same bodies (physics only: env steps per second, no rewards).

Usage (from the repository root, with the project's Python)::

    python bench/worlds_throughput.py                     # Walker-v0 (reference), Traverser-v0,
                                                          # CaveCrawler-v0, Climber-v2; batches 1,64,256
    python bench/worlds_throughput.py --quick             # batches 1,16, 50-step episodes (< 3 min)
    python bench/worlds_throughput.py --tasks Carrier-v0,Pusher-v0 --batches 1,64 --steps 100

What is measured (the method of ``bench/throughput.py``)
  * Bodies: ``--n-bodies`` 5x5 bodies drawn with ``bench/parity_worlds.py``'s sampler (EvoGym's
    ``sample_robot`` material weights, redrawn until connected with an actuator; seed ``--seed``),
    the same for every task, cycled over a batch, each placed where the task places its robot
    (taichi_vox: the world's ``robot_origin``; EvoGym: ``gymnasium.make(task, body=...)``).
  * Controller: the fixed square wave, 0.6 for env steps 0-4, 1.6 for 5-9, ... on every actuator.
    EvoGym gets it through ``EvoGymBase.step(env, {"robot": a})`` (clip, ``sim.set_action``,
    ``sim.step``): the task's reward, observation and termination are bypassed; a rollout stops
    only when the simulator reports instability (taichi_vox: a task id has no goal line, so it too
    stops only when unstable). Only env steps really simulated count on both sides.
  * taichi_vox env-steps/s: ``taichi_vox.evaluation.simulate`` (what ``evaluate`` runs) of the
    whole batch, CPU, f64, end to end; warmed up once at the same batch (1 step), then repeated
    until ``--min-time`` seconds were timed. The row also says whether the world's movable parts
    ran lazily (the shared untouched trajectory, simulated per instance only once a robot comes
    near) or eagerly (every instance simulates them: no movable parts, or a contact couples two
    of them), and how many instances the lazy run had to re-run eagerly.
  * EvoGym env-steps/s: ``max(n_bodies, 4 x workers)`` rollouts (the bodies cycled) of ``--steps``
    env steps, ``--evogym-workers`` (default ``os.cpu_count()``) forked worker processes at a
    time, one rollout per process (EvoGym can crash a long-lived process), env creation included
    (what an evolutionary run pays per evaluation); env steps / wall of the whole job. EvoGym is
    measured before the first taichi_vox row of a task and again after every row; a row's ratio
    uses the mean of the runs just before and after it (this 2-core VM drifts by +-20 % within
    minutes). The note gives EvoGym's per-process stepping rate without env creation.
  * taichi_vox memory per instance: in a fresh process, warm up with one robot (runtime, compile,
    the shared deck trajectory), reset the peak RSS counter (``/proc/self/clear_refs``), read RSS
    (``/proc/self/statm``), simulate ``--mem-batch`` robots for ``--steps`` env steps keeping the
    simulation alive, then (VmHWM - RSS before) / batch; the live growth (RSS after - before) is
    in the note.
  * EvoGym memory per env: in a fresh venv process, build, reset and step one env and drop it
    (warm-up), reset the peak counter, read RSS, build and reset ``--evogym-mem-envs`` envs (same
    bodies, cycled) and keep them, read RSS, step every one ``--steps`` env steps, then
    (VmHWM - RSS before) / envs. EvoGym keeps a snapshot of every env step in the simulator, so
    its memory grows with the episode; the note splits it into built + reset and stepping.

Output: markdown (tables and notes) printed and written to ``--out``
(default ``bench/out/worlds_throughput.md``), rewritten after every row (marked PARTIAL until done).

This file also runs inside the EvoGym venv (``--_evogym-run`` / ``--_evogym-mem``, called by the
parent): module level imports only the standard library and numpy, never taichi_vox.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import gc
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# numpy/stdlib only (this file also runs in the EvoGym venv); bench/ is on sys.path as the script's folder
from throughput import cycled, reset_peak_rss, statm_rss_bytes, status_kib

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEFAULT_VENV = Path(os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv"))
DEFAULT_TASKS = "Walker-v0,Traverser-v0,CaveCrawler-v0,Climber-v2"
DECISION_PERIOD = 5
LO, HI = 0.6, 1.6


def fixed_action(t: int, n_act: int) -> np.ndarray:
    return np.full(n_act, LO if (t // DECISION_PERIOD) % 2 == 0 else HI, dtype=np.float64)


# ----------------------------------------------------------------------------- bodies
def sample_bodies(n: int, seed: int) -> list[np.ndarray]:
    """``n`` 5x5 bodies from bench/parity_worlds.py's sampler (EvoGym's sample_robot weights)."""
    sys.path.insert(0, str(HERE))
    try:
        from parity_worlds import sample_bodies as sample
    finally:
        sys.path.remove(str(HERE))
    return sample(n, seed, 13)


# ============================================================================= EvoGym side
# (runs in the EvoGym venv: no taichi_vox import)
def _evogym_make(task: str, body: np.ndarray):
    import random

    import gymnasium
    import evogym.envs  # noqa: F401  (registers the tasks)

    random.seed(0)  # Catcher-v0 draws its placement from Python's random
    wrapped = gymnasium.make(task, body=np.asarray(body, dtype=np.int64))
    wrapped.reset(seed=0)
    env = wrapped.unwrapped
    return wrapped, env, int(env.get_dim_action_space("robot"))


def _evogym_step(env, t: int, n_act: int) -> bool:
    """One env step of physics (clip, set_action, sim.step); True when unstable."""
    from evogym.envs.base import EvoGymBase

    return bool(EvoGymBase.step(env, {"robot": fixed_action(t, n_act)}))


def _evogym_rollout_child(task, body, steps, out_path):
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # the C++ side prints
    rec = {}
    try:
        t0 = time.perf_counter()
        wrapped, env, n_act = _evogym_make(task, body)
        t1 = time.perf_counter()
        n, unstable = 0, False
        for t in range(steps):
            n = t + 1
            if _evogym_step(env, t, n_act):
                unstable = True
                break
        t2 = time.perf_counter()
        rec = dict(status="ok", steps=n, unstable=unstable, make_s=t1 - t0, step_s=t2 - t1,
                   n_points=int(env.sim.pos_at_time(env.sim.get_time()).shape[1]))
        wrapped.close()
    except Exception as exc:  # reported to the parent
        rec = dict(status="error", message=f"{type(exc).__name__}: {exc}")
    with open(out_path + ".tmp", "w") as f:
        json.dump(rec, f)
    os.replace(out_path + ".tmp", out_path)
    os._exit(0)  # skip EvoGym's destructors


def evogym_run(job: dict) -> dict:
    """Every rollout of the job in its own forked child, ``workers`` at a time."""
    import multiprocessing as mp

    import gymnasium  # noqa: F401  -- imported before forking: children start warm
    import evogym.envs  # noqa: F401

    ctx = mp.get_context("fork")
    bodies = [np.asarray(b, dtype=np.int64) for b in job["bodies"]]
    task, steps, workers, timeout = job["task"], int(job["steps"]), int(job["workers"]), float(job["timeout"])
    recs: list[dict | None] = [None] * len(bodies)
    pending, running = list(range(len(bodies))), {}
    with tempfile.TemporaryDirectory(prefix="tvox_worlds_evogym_") as tmp:
        t_start = time.perf_counter()
        while pending or running:
            while pending and len(running) < workers:
                i = pending.pop(0)
                out = os.path.join(tmp, f"r{i}.json")
                p = ctx.Process(target=_evogym_rollout_child, args=(task, bodies[i], steps, out), daemon=True)
                p.start()
                running[i] = (p, time.perf_counter(), out)
            time.sleep(0.002)
            for i in list(running):
                p, t0, out = running[i]
                if p.is_alive() and time.perf_counter() - t0 <= timeout:
                    continue
                if p.is_alive():
                    p.kill()
                    p.join()
                    recs[i] = dict(status="timeout", message=f"killed after {timeout:g} s")
                else:
                    p.join()
                    if os.path.exists(out):
                        with open(out) as f:
                            recs[i] = json.load(f)
                    else:
                        recs[i] = dict(status="crash", message=f"child died (exit code {p.exitcode})")
                del running[i]
        wall = time.perf_counter() - t_start
    ok = [r for r in recs if r["status"] == "ok"]
    total = sum(r["steps"] for r in ok)
    step_s = sum(r["step_s"] for r in ok)
    return dict(wall_s=wall, steps_total=total, steps_per_s=total / wall if ok else float("nan"),
                per_process_step_rate=total / step_s if step_s > 0 else float("nan"),
                mean_make_s=float(np.mean([r["make_s"] for r in ok])) if ok else float("nan"),
                n=len(recs), n_ok=len(ok), n_unstable=sum(bool(r["unstable"]) for r in ok),
                n_points=sorted({r["n_points"] for r in ok}),
                failures=[f"body {i}: {r['status']} {r.get('message', '')}" for i, r in enumerate(recs)
                          if r["status"] != "ok"], workers=workers)


def evogym_mem(job: dict) -> dict:
    """RSS growth per env: k envs built, reset and stepped in this (fresh) process."""
    import contextlib
    import io

    bodies = [np.asarray(b, dtype=np.int64) for b in job["bodies"]]
    task, steps, k = job["task"], int(job["steps"]), int(job["envs"])
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink):
        wrapped, env, n_act = _evogym_make(task, bodies[0])  # warm-up: imports, first allocations
        for t in range(min(steps, 10)):
            _evogym_step(env, t, n_act)
        wrapped.close()
        del wrapped, env
        gc.collect()
        cleared = reset_peak_rss()
        rss0 = statm_rss_bytes()
        envs = [_evogym_make(task, b) for b in cycled(bodies, k)]
        rss_built = statm_rss_bytes()
        n_steps = 0
        for _w, env, n_act in envs:
            for t in range(steps):
                n_steps += 1
                if _evogym_step(env, t, n_act):
                    break
        rss1 = statm_rss_bytes()
        hwm1 = status_kib("VmHWM")
    return dict(envs=k, steps=steps, steps_simulated=n_steps, rss0=rss0, rss_built=rss_built, rss1=rss1,
                hwm1_kib=hwm1, peak_reset=cleared)


# ============================================================================= taichi_vox side
def tv_memory_child(task: str, bodies, batch: int, steps: int) -> dict:
    import taichi_vox as tv
    from taichi_vox.evaluation import simulate

    bs = cycled(bodies, batch)
    tv.evaluate(bs[:1], env=task, controller="fixed", steps=1, arch="cpu", precision="f64")
    gc.collect()
    cleared = reset_peak_rss()
    rss0 = statm_rss_bytes()
    res, sim = simulate(bs, env=task, controller="fixed", steps=steps, arch="cpu", precision="f64")
    rss1 = statm_rss_bytes()
    hwm1 = status_kib("VmHWM")
    out = dict(batch=batch, steps=steps, rss0=rss0, rss1=rss1, hwm1_kib=hwm1, peak_reset=cleared,
               steps_simulated=int(np.sum(res.steps)), deck_mode=int(sim.deck_mode),
               eager_reruns=int(sim.eager_reruns))
    del sim
    return out


def measure_tv(task: str, bodies, batch: int, steps: int, min_time: float) -> dict:
    from taichi_vox.evaluation import simulate
    from taichi_vox.kernels import layout as L

    bs = cycled(bodies, batch)
    simulate(bs, env=task, controller="fixed", steps=1, arch="cpu", precision="f64")  # warm-up
    total_steps, wall, reps, modes, reruns, unstable = 0, 0.0, 0, set(), 0, 0
    while True:
        t0 = time.perf_counter()
        res, sim = simulate(bs, env=task, controller="fixed", steps=steps, arch="cpu", precision="f64")
        wall += time.perf_counter() - t0
        total_steps += int(np.sum(res.steps))
        unstable = int(np.sum(res.unstable))
        modes.add("lazy" if sim.deck_mode == L.DECK.lazy else "eager")
        reruns = max(reruns, int(sim.eager_reruns))
        reps += 1
        del sim
        if wall >= min_time or reps >= 20:
            break
    return dict(steps_per_s=total_steps / wall, reps=reps, wall=wall, mode="/".join(sorted(modes)),
                eager_reruns=reruns, unstable=unstable, mean_steps=total_steps / reps / batch)


def world_info(task: str) -> dict:
    from taichi_vox.kernels.simulation import BatchSimulation, _probe_robot, shared_deck
    from taichi_vox.envs.worlds import get_world
    from taichi_vox.kernels import layout as L
    from taichi_vox.kernels.runtime import ensure_runtime

    ensure_runtime("cpu")  # a BatchSimulation holds device arrays: Taichi must be initialised
    w = get_world(task)
    t = BatchSimulation(_probe_robot(w), w, "f64", "cpu", lazy_deck=False).terrain
    movable_points = int((~w.terrain.fixed).sum())
    if not w.soft_terrain:
        lazy = "none (nothing movable)"
    elif t.n_groups > L.MAX_GROUPS:
        lazy = f"eager ({t.n_groups} groups > {L.MAX_GROUPS})"
    elif shared_deck(w, "f64", "cpu", 500) is None:
        lazy = "eager (a contact couples two movable groups)"
    else:
        lazy = "lazy"
    return dict(objects=len(w.objects), terrain_points=int(w.terrain.n_points), movable_points=movable_points,
                groups=int(t.n_groups), lazy=lazy)


# ============================================================================= parent
def run_child(args_list: list[str], python: str | Path = sys.executable, timeout: float = 3600,
              env_extra: dict | None = None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    if env_extra:
        env.update(env_extra)
    proc = subprocess.run([str(python), str(Path(__file__).resolve()), *args_list], capture_output=True,
                          text=True, env=env, cwd=str(REPO), timeout=timeout)
    for line in reversed(proc.stdout.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"child {args_list[0]} failed (rc {proc.returncode}): {proc.stderr.strip()[-1500:]}")


def job_file(tmp: str, name: str, **job) -> str:
    job = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in job.items()}
    job["bodies"] = [np.asarray(b).tolist() for b in job["bodies"]]
    path = os.path.join(tmp, name)
    with open(path, "w") as f:
        json.dump(job, f)
    return path


def fmt_int(v) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:,.0f}"


def fmt_kib(v) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:,.1f}"


def md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "/") for c in r) + " |" for r in rows]
    return "\n".join(out)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default=None, help=f"comma list of EvoGym task ids (default {DEFAULT_TASKS}; "
                                                  "Walker-v0 is added first as the reference row)")
    ap.add_argument("--batches", default=None, help="comma list of batch sizes (default 1,64,256; quick 1,16)")
    ap.add_argument("--steps", type=int, default=None, help="env steps per episode (default 200; quick 50)")
    ap.add_argument("--quick", action="store_true", help="batches 1,16, 50 steps, small memory runs (< 3 min)")
    ap.add_argument("--n-bodies", type=int, default=8, help="distinct sampled 5x5 bodies (default 8)")
    ap.add_argument("--seed", type=int, default=0, help="body sampler seed (default 0)")
    ap.add_argument("--min-time", type=float, default=None, help="seconds timed per taichi_vox row "
                                                                "(default 3; quick 1)")
    ap.add_argument("--mem-batch", type=int, default=None, help="taichi_vox instances in the memory run "
                                                                "(default: the largest batch)")
    ap.add_argument("--evogym-mem-envs", type=int, default=None, help="EvoGym envs in the memory run "
                                                                      "(default 16; quick 8)")
    ap.add_argument("--evogym-workers", type=int, default=None, help="default os.cpu_count()")
    ap.add_argument("--evogym-timeout", type=float, default=300.0, help="seconds per EvoGym rollout")
    ap.add_argument("--venv", default=str(DEFAULT_VENV), help="EvoGym 2.0.0 venv (dir or python)")
    ap.add_argument("--skip", default="", help="comma list of parts to skip: memory,evogym")
    ap.add_argument("--out", default=str(HERE / "out" / "worlds_throughput.md"))
    ap.add_argument("--_evogym-run", dest="evogym_run", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--_evogym-mem", dest="evogym_mem", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--_tv-mem", dest="tv_mem", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    q = args.quick
    args.batches = args.batches or ("1,16" if q else "1,64,256")
    args.steps = args.steps or (50 if q else 200)
    args.min_time = args.min_time if args.min_time is not None else (1.0 if q else 3.0)
    args.evogym_mem_envs = args.evogym_mem_envs or (8 if q else 16)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    for mode in ("evogym_run", "evogym_mem", "tv_mem"):
        path = getattr(args, mode)
        if path:
            with open(path) as f:
                job = json.load(f)
            if mode == "evogym_run":
                out = evogym_run(job)
            elif mode == "evogym_mem":
                out = evogym_mem(job)
            else:
                out = tv_memory_child(job["task"], [np.asarray(b) for b in job["bodies"]], int(job["batch"]),
                                      int(job["steps"]))
            print(json.dumps(out))
            return 0

    started = time.perf_counter()
    tasks = [t.strip() for t in (args.tasks or DEFAULT_TASKS).split(",") if t.strip()]
    if "Walker-v0" not in tasks:
        tasks.insert(0, "Walker-v0")
    batches = [int(b) for b in args.batches.split(",") if b.strip()]
    steps = args.steps
    mem_batch = args.mem_batch or max(batches)
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    workers = args.evogym_workers or os.cpu_count() or 1
    py = Path(args.venv)
    if py.is_dir():
        py = py / "bin" / "python"
    if "evogym" not in skip and not py.exists():
        print(f"NOTICE: no EvoGym venv Python at {py}; EvoGym columns skipped", file=sys.stderr)
        skip.add("evogym")
    bodies = sample_bodies(args.n_bodies, args.seed)
    n_evo = max(len(bodies), 4 * workers)
    out_path = Path(args.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    command = " ".join(["python bench/worlds_throughput.py", *(sys.argv[1:] if argv is None else argv)])
    tmp = tempfile.mkdtemp(prefix="tvox_worlds_thr_")

    def log(msg):
        print(f"[{time.perf_counter() - started:7.1f}s] {msg}", file=sys.stderr, flush=True)

    thr_rows, mem_rows, info_rows, notes = [], [], [], []

    def evogym_sps(task: str) -> dict | None:
        if "evogym" in skip:
            return None
        jf = job_file(tmp, f"{task}_run.json", task=task, bodies=cycled(bodies, n_evo), steps=steps,
                      workers=workers, timeout=args.evogym_timeout)
        try:
            r = run_child(["--_evogym-run", jf], python=py)
        except Exception as exc:
            notes.append(f"{task}: EvoGym run failed: {str(exc)[:200]}")
            return None
        if r["failures"]:
            notes.append(f"{task}: EvoGym rollouts not ok: " + "; ".join(r["failures"])[:300])
        return r

    def emit(final=False):
        try:
            import taichi

            ti_v = ".".join(map(str, taichi.__version__))
        except Exception:
            ti_v = "?"
        load = os.getloadavg()
        head = (f"# taichi_vox vs EvoGym 2.0.0 in the largest task worlds\n\n"
                f"CPU ({platform.processor() or platform.machine()}, {os.cpu_count()} CPUs), taichi {ti_v}, "
                f"f64; load avg {load[0]:.2f}/{load[1]:.2f}/{load[2]:.2f}; "
                f"{_dt.datetime.now().isoformat(timespec='seconds')}; wall so far "
                f"{time.perf_counter() - started:.0f} s  \ncommand: `{command}`"
                + ("" if final else "  \n**PARTIAL: run in progress or interrupted**"))
        body_s = ", ".join("".join(map(str, b.ravel())) for b in bodies)
        all_notes = [
            f"bodies: {len(bodies)} sampled 5x5 bodies (bench/parity_worlds.py sampler, seed {args.seed}), "
            f"row-major cell codes: {body_s}; cycled over each batch; EvoGym runs {n_evo} rollouts "
            f"({workers} worker processes, one process per rollout, env creation included)",
            f"fixed controller (0.6 / 1.6 every {DECISION_PERIOD} env steps), {steps}-step episodes, physics only "
            "(no reward / observation); env-steps/s counts only steps really simulated (an unstable robot stops)",
            "ratio = taichi_vox / mean(EvoGym before, EvoGym after) env-steps/s; EvoGym per process = its "
            "stepping rate inside one process, env creation excluded",
            f"memory: taichi_vox = (VmHWM - RSS before) / batch of a {steps}-step simulate of --mem-batch "
            "instances in a fresh process after a 1-robot warm-up (shared static terrain and the shared lazy "
            "deck trajectory are not per instance); EvoGym = (VmHWM - RSS before) / envs for envs built, reset "
            f"and stepped {steps} env steps in one fresh process (EvoGym stores a snapshot per env step)",
        ] + notes
        text = head + "\n\n## Worlds\n\n" + md_table(
            ["task", "world objects", "terrain points (movable)", "movable groups", "taichi_vox movable parts"],
            info_rows) + "\n\n## Throughput (env-steps/s, CPU f64)\n\n" + md_table(
            ["task", "batch", "taichi_vox", "EvoGym (before / after)", "ratio", "mode", "note"],
            thr_rows) + "\n\n## Memory per instance (KiB)\n\n" + md_table(
            ["task", "taichi_vox KiB/instance", "EvoGym KiB/env", "EvoGym / taichi_vox", "note"],
            mem_rows) + "\n\n## Notes\n\n" + "\n".join(f"- {n}" for n in all_notes) + "\n"
        out_path.write_text(text)
        if final:
            print(text)

    import taichi_vox  # noqa: F401  -- imported before any timing
    from taichi_vox.kernels import layout as L

    for task in tasks:
        try:
            info = world_info(task)
        except Exception as exc:
            notes.append(f"{task}: taichi_vox cannot build the world: {exc}")
            emit()
            continue
        info_rows.append([task, info["objects"], f"{info['terrain_points']} ({info['movable_points']})",
                          info["groups"], info["lazy"]])
        log(f"{task}: {info}")
        log(f"{task}: EvoGym ({n_evo} rollouts, {workers} workers) ...")
        evo = evogym_sps(task)
        for batch in batches:
            log(f"{task}: taichi_vox batch {batch} ...")
            try:
                r = measure_tv(task, bodies, batch, steps, args.min_time)
            except Exception as exc:
                thr_rows.append([task, batch, "failed", "", "", "", str(exc)[:150]])
                emit()
                continue
            after = evogym_sps(task) if evo is not None else None
            if evo is not None and after is not None:
                base = (evo["steps_per_s"] + after["steps_per_s"]) / 2
                evo_s = (f"{fmt_int(evo['steps_per_s'])} / {fmt_int(after['steps_per_s'])} "
                         f"(per process {fmt_int(after['per_process_step_rate'])})")
                ratio = f"{r['steps_per_s'] / base:.2f}x"
            else:
                evo_s, ratio = "n/a", ""
            note = f"{r['reps']} rep(s), {r['wall']:.1f} s; mean {r['mean_steps']:.0f} steps/robot"
            if r["unstable"]:
                note += f"; {r['unstable']} unstable"
            if r["eager_reruns"]:
                note += f"; {r['eager_reruns']} instance(s) re-run eagerly"
            if evo is not None and after is not None:
                lo, hi = sorted((evo["steps_per_s"], after["steps_per_s"]))
                if hi > 1.25 * lo:
                    note += f"; EvoGym drifted {hi / lo - 1:.0%} between before and after (shared machine)"
            if after is not None and after["n_unstable"]:
                note += f"; EvoGym {after['n_unstable']}/{after['n_ok']} unstable"
            mode = r["mode"] if info["movable_points"] else "nothing movable"
            thr_rows.append([task, batch, fmt_int(r["steps_per_s"]), evo_s, ratio, mode, note])
            log(f"{task} batch {batch}: taichi_vox {r['steps_per_s']:.0f}/s, EvoGym {evo_s}, {ratio}")
            if after is not None:
                evo = after
            emit()

        if "memory" in skip:
            continue
        log(f"{task}: memory (taichi_vox batch {mem_batch}, EvoGym {args.evogym_mem_envs} envs) ...")
        tv_kib, tv_note = float("nan"), ""
        try:
            jf = job_file(tmp, f"{task}_tvmem.json", task=task, bodies=bodies, batch=mem_batch, steps=steps)
            m = run_child(["--_tv-mem", jf])
            live = (m["rss1"] - m["rss0"]) / m["batch"] / 1024
            tv_kib = (m["hwm1_kib"] * 1024 - m["rss0"]) / m["batch"] / 1024 if m["peak_reset"] else live
            mode = ("lazy" if m["deck_mode"] == L.DECK.lazy else "eager") if info["movable_points"] \
                else "nothing movable"
            tv_note = f"taichi_vox: batch {m['batch']}, live {live:.1f} KiB/instance, {mode}"
            if m["eager_reruns"]:
                tv_note += f" ({m['eager_reruns']} re-run eagerly)"
        except Exception as exc:
            tv_note = f"taichi_vox memory failed: {str(exc)[:150]}"
        evo_kib, evo_note = float("nan"), ""
        if "evogym" not in skip:
            try:
                jf = job_file(tmp, f"{task}_evomem.json", task=task, bodies=bodies, steps=steps,
                              envs=args.evogym_mem_envs)
                e = run_child(["--_evogym-mem", jf], python=py)
                k = e["envs"]
                built = (e["rss_built"] - e["rss0"]) / k / 1024
                evo_kib = (e["hwm1_kib"] * 1024 - e["rss0"]) / k / 1024 if e["peak_reset"] \
                    else (e["rss1"] - e["rss0"]) / k / 1024
                evo_note = (f"EvoGym: {k} envs, {built:.1f} KiB/env built + reset, "
                            f"+{evo_kib - built:.1f} after {e['steps_simulated'] / k:.0f} steps each")
            except Exception as exc:
                evo_note = f"EvoGym memory failed: {str(exc)[:150]}"
        ratio = f"{evo_kib / tv_kib:.1f}x" if np.isfinite(evo_kib) and np.isfinite(tv_kib) and tv_kib > 0 else ""
        mem_rows.append([task, fmt_kib(tv_kib), fmt_kib(evo_kib), ratio, "; ".join(x for x in (tv_note, evo_note) if x)])
        log(f"{task}: memory taichi_vox {tv_kib:.1f} KiB, EvoGym {evo_kib:.1f} KiB")
        emit()

    emit(final=True)
    shutil.rmtree(tmp, ignore_errors=True)
    log(f"wrote {out_path}; total wall {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
