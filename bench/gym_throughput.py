"""Env steps per second through the gymnasium API: taichi_vox's batched VectorEnv against EvoGym
2.0.0's own gymnasium envs, on the same bodies, measured in the same run.

Usage (from the repository root, with the project's Python)::

    python bench/gym_throughput.py                      # Walker-v0, Carrier-v0, UpStepper-v0; N = 1,16,64,256; biped
    python bench/gym_throughput.py --quick              # N = 1,16,64, 100 steps, 2 bodies (< 2 min)
    python bench/gym_throughput.py --tasks Climber-v0,Traverser-v0 --batches 1,256 --steps 100

What is measured
  * Bodies: ``--body biped`` (the default, as issue 20 measures): the 5x5 biped of
    ``bench/parity_worlds.py`` in every environment; ``--body sampled``: ``--n-bodies`` 5x5 bodies
    from ``bench/parity_worlds.py``'s sampler (EvoGym's ``sample_robot`` weights, redrawn until
    connected with an actuator; seed ``--seed``). The same for every task and both simulators.
  * taichi_vox: ``gymnasium.make_vec("taichi_vox/<task>", num_envs=N,
    vectorization_mode="vector_entry_point", bodies=<the bodies cycled over N>, arch="cpu",
    precision="f64")``, ``reset(seed=0)``, ``--warmup`` steps (the first compiles), then ``--steps``
    calls of ``step(actions)`` with fresh uniform [0.6, 1.6] actions (N, A) drawn each call, one
    action row per env from Python, gymnasium's next-step autoreset as it comes (an env that ended
    is reset by the next call: that call counts as a step of it, as in any gymnasium loop; the
    number is in the table). env-steps/s = N x steps / wall of the step loop. Construction and
    reset (compiles included) are timed separately ("make + reset").
  * EvoGym: its registered envs (``gymnasium.make(task, body=b)``: TimeLimit, OrderEnforcing,
    passive checker) in ``gymnasium.vector.AsyncVectorEnv`` with ``--workers`` environments,
    one env per worker process (default 2 = the cores here), made by ``gymnasium.make_vec(task,
    num_envs=workers, vectorization_mode="async", body=b)`` once per body (the workers of one
    vector env must share action spaces, so one body at a time, every body in turn), ``reset``,
    then ``--steps`` steps of the same kind of random actions with gymnasium's autoreset;
    env-steps/s = workers x steps x bodies / total wall of the step loops (creation excluded, as
    for taichi_vox). It runs in the EvoGym venv (``--venv``) in a fresh process per measurement,
    before the first taichi_vox row of a task and again after every row; a row's ratio uses the
    mean of the EvoGym runs just before and after it (this 2-core VM is shared and drifts by
    +-20 % within minutes; both numbers are shown).

Output: the table printed and written as markdown to ``--out`` (default
``bench/out/gym_throughput.md``). A benchmark, not a test: exit code 0 when every row ran.

This file also runs inside the EvoGym venv (``--_evogym-run JOB.json``, called by the parent):
module level imports only the standard library and numpy, never taichi_vox.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEFAULT_VENV = Path(os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv"))
DEFAULT_TASKS = "Walker-v0,Carrier-v0,UpStepper-v0"  # flat; a movable box; floor sensing
LO, HI = 0.6, 1.6

warnings.filterwarnings("ignore", message=".*is out of date.*")


def sample_bodies(n: int, seed: int) -> list[np.ndarray]:
    """``n`` 5x5 bodies from bench/parity_worlds.py's sampler (EvoGym's sample_robot weights)."""
    sys.path.insert(0, str(HERE))
    try:
        from parity_worlds import sample_bodies as sample
    finally:
        sys.path.remove(str(HERE))
    return sample(n, seed, 17)


def biped() -> list[np.ndarray]:
    """The 5x5 biped of bench/parity_worlds.py (one body: every environment gets it)."""
    sys.path.insert(0, str(HERE))
    try:
        from parity_worlds import BIPED
    finally:
        sys.path.remove(str(HERE))
    return [np.asarray(BIPED)]


def cycled(bodies, n):
    return [bodies[i % len(bodies)] for i in range(n)]


# ============================================================================= EvoGym side
# (runs in the EvoGym venv: no taichi_vox import)
def evogym_run(job: dict) -> dict:
    """Every body in turn: AsyncVectorEnv of ``workers`` envs of it, reset, ``steps`` random steps."""
    import contextlib
    import io

    import gymnasium
    import evogym.envs  # noqa: F401  (registers the tasks)

    task, steps, workers = job["task"], int(job["steps"]), int(job["workers"])
    rng = np.random.default_rng(int(job["seed"]))
    total, step_wall, make_wall, autoresets = 0, 0.0, 0.0, 0
    for body in job["bodies"]:
        body = np.asarray(body, dtype=np.int64)
        with contextlib.redirect_stdout(io.StringIO()):
            t0 = time.perf_counter()
            env = gymnasium.make_vec(task, num_envs=workers, vectorization_mode="async", body=body)
            env.reset(seed=int(job["seed"]))
            t1 = time.perf_counter()
            shape = env.action_space.shape
            for _ in range(steps):
                _, _, term, trunc, _ = env.step(rng.uniform(LO, HI, size=shape))
                autoresets += int(np.sum(term | trunc))
            t2 = time.perf_counter()
            env.close()
        total += workers * steps
        step_wall += t2 - t1
        make_wall += t1 - t0
    return dict(steps_per_s=total / step_wall, steps=total, step_wall=step_wall, make_wall=make_wall,
                autoresets=autoresets, workers=workers, bodies=len(job["bodies"]))


# ============================================================================= taichi_vox side
def measure_tv(task: str, bodies, n: int, steps: int, warmup: int, seed: int) -> dict:
    import gymnasium

    import taichi_vox  # noqa: F401  (registers taichi_vox/<id>)

    t0 = time.perf_counter()
    env = gymnasium.make_vec(f"taichi_vox/{task}", num_envs=n, vectorization_mode="vector_entry_point",
                             bodies=cycled(bodies, n), arch="cpu", precision="f64")
    env.reset(seed=seed)
    make = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape
    for _ in range(warmup):
        env.step(rng.uniform(LO, HI, size=shape))
    autoresets = 0
    t1 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(LO, HI, size=shape))
        autoresets += int(np.sum(np.asarray(term) | np.asarray(trunc)))
    wall = time.perf_counter() - t1
    env.close()
    return dict(steps_per_s=n * steps / wall, wall=wall, make=make, autoresets=autoresets,
                obs_dim=int(env.single_observation_space.shape[0]), act_dim=int(shape[1]))


# ============================================================================= parent
def run_evogym(python: Path, tmp: str, task: str, bodies, steps: int, workers: int, seed: int,
               timeout: float) -> dict:
    path = os.path.join(tmp, "job.json")
    with open(path, "w") as f:
        json.dump(dict(task=task, bodies=[np.asarray(b).tolist() for b in bodies], steps=steps, workers=workers,
                       seed=seed), f)
    proc = subprocess.run([str(python), str(Path(__file__).resolve()), "--_evogym-run", path], capture_output=True,
                          text=True, timeout=timeout, cwd=str(ROOT))
    for line in reversed(proc.stdout.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"EvoGym run failed (rc {proc.returncode}): {proc.stderr.strip()[-1500:]}")


def fmt_int(v) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:,.0f}"


def md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def print_table(header, rows) -> None:
    t = [header] + [[str(c) for c in r] for r in rows]
    w = [max(len(r[j]) for r in t) for j in range(len(header))]
    for k, r in enumerate(t):
        print("  ".join(c.ljust(w[j]) for j, c in enumerate(r)))
        if k == 0:
            print("  ".join("-" * x for x in w))


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", default=DEFAULT_TASKS, help=f"comma-separated task ids (default {DEFAULT_TASKS})")
    ap.add_argument("--batches", default=None, help="taichi_vox num_envs values (default 1,16,64,256; --quick 1,16,64)")
    ap.add_argument("--steps", type=int, default=None, help="timed step calls per row (default 200; --quick 100)")
    ap.add_argument("--warmup", type=int, default=5, help="untimed taichi_vox step calls first (default 5)")
    ap.add_argument("--body", choices=("biped", "sampled"), default="biped",
                    help="biped: the 5x5 biped in every env (default); sampled: --n-bodies sampled 5x5 bodies")
    ap.add_argument("--n-bodies", type=int, default=None, help="with --body sampled: 5x5 bodies (default 4; --quick 2)")
    ap.add_argument("--workers", type=int, default=2, help="EvoGym AsyncVectorEnv workers = envs (default 2)")
    ap.add_argument("--seed", type=int, default=0, help="seed of bodies and actions (default 0)")
    ap.add_argument("--venv", default=str(DEFAULT_VENV), help=f"venv with evogym==2.0.0 (default {DEFAULT_VENV})")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per EvoGym measurement (default 600)")
    ap.add_argument("--quick", action="store_true", help="N = 1,16,64, 100 steps, 2 bodies (under 2 minutes)")
    ap.add_argument("--out", default=str(HERE / "out" / "gym_throughput.md"), help="markdown output")
    ap.add_argument("--_evogym-run", dest="evogym_job", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.batches = [int(x) for x in (args.batches or ("1,16,64" if args.quick else "1,16,64,256")).split(",")]
    args.steps = args.steps or (100 if args.quick else 200)
    args.n_bodies = args.n_bodies or (2 if args.quick else 4)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.evogym_job:  # inside the EvoGym venv
        with open(args.evogym_job) as f:
            job = json.load(f)
        print(json.dumps(evogym_run(job)), flush=True)
        return 0
    if str(ROOT) not in sys.path:  # this checkout's taichi_vox, not whichever one is installed
        sys.path.insert(0, str(ROOT))
    python = Path(args.venv) / "bin" / "python"
    if not python.exists():
        raise SystemExit(f"[gym_throughput] no Python at {python}: pass --venv DIR of a venv with evogym==2.0.0")
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    bodies = biped() if args.body == "biped" else sample_bodies(args.n_bodies, args.seed)
    t_start = time.perf_counter()
    started = _dt.datetime.now().isoformat(timespec="seconds")

    def log(msg):
        print(f"[gym_throughput] {msg}", flush=True)

    header = ["task", "N", "taichi_vox env-steps/s", "EvoGym env-steps/s (before / after)", "ratio",
              "taichi_vox make + reset", "autoresets (taichi_vox / EvoGym)", "obs / act size"]
    rows, notes, failed = [], [], False
    with tempfile.TemporaryDirectory(prefix="gym_throughput_") as tmp:
        for task in tasks:
            try:
                before = run_evogym(python, tmp, task, bodies, args.steps, args.workers, args.seed, args.timeout)
            except Exception as exc:
                failed = True
                notes.append(f"{task}: EvoGym: {exc}")
                log(notes[-1])
                continue
            log(f"{task}: EvoGym {before['steps_per_s']:.0f} env-steps/s ({args.workers} workers)")
            for n in args.batches:
                try:
                    tv = measure_tv(task, bodies, n, args.steps, args.warmup, args.seed)
                except Exception as exc:
                    failed = True
                    rows.append([task, n, "error", "-", "-", "-", "-", "-"])
                    notes.append(f"{task} N={n}: taichi_vox: {type(exc).__name__}: {exc}")
                    log(notes[-1])
                    continue
                after = run_evogym(python, tmp, task, bodies, args.steps, args.workers, args.seed, args.timeout)
                evo = 0.5 * (before["steps_per_s"] + after["steps_per_s"])
                rows.append([task, n, fmt_int(tv["steps_per_s"]),
                             f"{fmt_int(before['steps_per_s'])} / {fmt_int(after['steps_per_s'])}",
                             f"{tv['steps_per_s'] / evo:.2f}x", f"{tv['make']:.2f} s",
                             f"{tv['autoresets']} / {after['autoresets']}", f"{tv['obs_dim']} / {tv['act_dim']}"])
                log(f"{task} N={n}: taichi_vox {tv['steps_per_s']:.0f} env-steps/s, EvoGym after "
                    f"{after['steps_per_s']:.0f}: {tv['steps_per_s'] / evo:.2f}x")
                before = after
    wall = time.perf_counter() - t_start
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    meta = [f"CPU ({platform.machine()}, {os.cpu_count()} CPUs), taichi_vox arch=cpu, f64; {started}; load avg "
            f"at the end {load}; wall {wall:.0f} s",
            f"command: `python bench/gym_throughput.py {' '.join(argv if argv is not None else sys.argv[1:])}`",
            "",
            ("the 5x5 biped in every env" if args.body == "biped" else
             f"{args.n_bodies} sampled 5x5 bodies (seed {args.seed})") + f", {args.steps} timed step calls of uniform "
            f"[0.6, 1.6] actions per row. taichi_vox: one `make_vec(num_envs=N, bodies=...)` (bodies cycled), "
            f"one kernel call per step for all N, {args.warmup} warm-up calls untimed. EvoGym 2.0.0: its own envs "
            f"in `gymnasium.vector.AsyncVectorEnv` ({args.workers} workers, one env per process), one body at a "
            f"time (every body in turn), creation excluded; measured before and after each taichi_vox row, "
            f"ratio = taichi_vox / mean(before, after)."]
    md = "# taichi_vox VectorEnv vs EvoGym 2.0.0 through gymnasium: env steps per second\n\n" + "  \n".join(
        meta[:2]) + "\n\n" + meta[3] + "\n\n" + md_table(header, rows) + "\n"
    if notes:
        md += "\nNotes:\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(md)
    print()
    print_table(header, rows)
    for n in notes:
        print("  " + n)
    log(f"wall {wall:.0f} s; wrote {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
