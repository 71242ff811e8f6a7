"""PPO on the biped in Walker-v0: stable-baselines3 on EvoGym 2.0.0 with EvoGym's example
defaults against `tvox ppo` with taichi_vox's batched defaults, and 16 bodies trained in one
batch against the raw VectorEnv's throughput.

Usage (from the repository root, with the project's Python)::

    python bench/ppo_speed.py                                  # every part, then the table
    python bench/ppo_speed.py --parts sb3-1e4,tvox,batch16     # the cheap parts (~25 min here)
    python bench/ppo_speed.py --parts sb3-1e5 --seeds 0        # one long run (~20 min here)
    python bench/ppo_speed.py --parts table                    # the table from the cached results

Each (part, seed) result is cached as JSON in ``--cache`` (default ``bench/out/ppo_speed/``)
and reused unless ``--force``; the table uses whatever the cache holds, so parts can run at
different times (then they did not run in the same machine state: the table says when each
row ran).

Parts
  * ``sb3-1e4``, ``sb3-1e5``: EvoGym's own ``examples/ppo/run.py`` ``run_ppo`` (its code, unchanged,
    from a copy of ``../shared/anchors/evogym-examples``) in the EvoGym venv (``--venv``,
    ``$TVOX_EVOGYM_VENV``), one child process per seed, with EvoGym's ``args.py`` defaults
    (n_steps 128, batch 4, 4 epochs, lr 2.5e-4, gamma 0.99, GAE 0.95, clip 0.1, ent 0.01, vf 0.5,
    max grad norm 0.5, one env, eval every 1e5 timesteps and at the end, one eval episode) and
    ``--total-timesteps`` 1e4 / 1e5; ``seed`` is run_ppo's env seed (SB3's own is unseeded, as
    in the examples). ``eval_return`` is what run_ppo returns: the best evaluation of EvoGym's
    callback, which evaluates the *stochastic* policy; ``eval_return_deterministic`` is the
    saved model evaluated with eval_policy(deterministic_policy=True). Wall time: the child's
    whole life (imports, env creation, training, EvoGym's evaluations), not the extra
    deterministic evaluation.
  * ``tvox``: ``tvox ppo --env Walker-v0 --body biped.json --timesteps 400000 --seeds S`` with
    taichi_vox's defaults, one fresh process per seed, timed from outside (start-up, kernel
    compile, training, evaluations, writing). With ``--cold`` (the default) Taichi's offline
    cache is a fresh directory, so the kernels compile from scratch. ``eval_return`` is
    summary.json's (the best evaluation of the deterministic policy, EvoGym's protocol).
  * ``batch16``: 16 different 5x5 bodies (bench/parity_worlds.py's sampler, seed 17, as
    gym_throughput.py) in one ``tvox ppo --bodies`` run at 5e4 timesteps each; its
    ``env_steps_per_s`` (rollouts and updates; evaluations and set-up excluded) against the raw
    ``VoxelVectorEnv`` on the same bodies and environment count (random actions, 300 steps,
    measured in a fresh process before and after the PPO run; their mean is the baseline).

Targets (issue 22): median tvox eval return >= median SB3 at 1e5; every tvox wall time <= the
SB3 wall time at 1e4 (median); batch16 throughput >= 75 % of the raw VectorEnv's.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
EXAMPLES = ROOT.parent / "shared" / "anchors" / "evogym-examples"
DEFAULT_VENV = Path(os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv"))
BIPED = [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]
PARTS = ("sb3-1e4", "sb3-1e5", "tvox", "batch16")
TVOX_TIMESTEPS = 400_000
BATCH_TIMESTEPS = 50_000
BATCH_BODIES = 16

# --------------------------------------------------------------------------- EvoGym child
SB3_CHILD = r"""
import json, os, sys, time
t0 = time.perf_counter()
examples, timesteps, seed, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
sys.path.insert(0, examples)
os.chdir(examples)
import argparse
import numpy as np
from ppo.args import add_ppo_args
from ppo.run import run_ppo
from ppo.eval import eval_policy
parser = argparse.ArgumentParser()
add_ppo_args(parser)
args = parser.parse_args(["--total-timesteps", str(timesteps), "--verbose-ppo", "0"])
body = np.array(BIPED_JSON)
import evogym.envs  # registers the tasks, as the examples do
from evogym import get_full_connectivity
connections = get_full_connectivity(body)
save = os.path.join(out, "model")
best = run_ppo(args, body, "Walker-v0", save, "biped", connections, seed=seed)
wall = time.perf_counter() - t0
from stable_baselines3 import PPO
model = PPO.load(os.path.join(save, "biped"))
det = eval_policy(model, body, "Walker-v0", n_evals=1, n_envs=1, connections=connections, deterministic_policy=True)
print("RESULT " + json.dumps({"eval_return": float(best), "eval_return_deterministic": float(np.mean(det)),
                              "wall_s": wall, "timesteps": int(model.num_timesteps)}))
"""


def _run_child(cmd, timeout: float, env=None):
    """subprocess.run, plus the child's CPU seconds (user + system, all its threads): on this
    shared machine the wall time mostly says how many other processes ran."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return proc, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run_sb3(venv: Path, timesteps: int, seed: int, timeout: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="ppo_speed_sb3_") as tmp:
        copy = Path(tmp) / "examples"
        shutil.copytree(EXAMPLES, copy)
        script = Path(tmp) / "child.py"
        script.write_text(SB3_CHILD.replace("BIPED_JSON", json.dumps(BIPED)))
        t0 = time.perf_counter()
        proc, cpu = _run_child([str(venv / "bin" / "python"), str(script), str(copy), str(timesteps), str(seed), tmp],
                               timeout)
        outer = time.perf_counter() - t0
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if proc.returncode != 0 or line is None:
        raise RuntimeError(f"SB3 child failed (rc {proc.returncode}): {proc.stderr.strip().splitlines()[-3:]}")
    return {**json.loads(line[7:]), "outer_wall_s": outer, "cpu_s": cpu}


# --------------------------------------------------------------------------- taichi_vox side
def _tvox_env(cold: bool, tmp: str) -> dict:
    env = dict(os.environ)
    if cold:
        env["TI_OFFLINE_CACHE_FILE_PATH"] = str(Path(tmp) / "ticache")
    return env


def _summary_or_raise(proc, out: Path) -> dict:
    """summary.json of a finished run (a crash at interpreter exit after it was written, which
    Taichi does now and then, still leaves a complete run; the rc is recorded)."""
    path = out / "summary.json"
    if not path.exists():
        raise RuntimeError(f"tvox ppo failed (rc {proc.returncode}): {proc.stderr.strip().splitlines()[-3:]}")
    return json.loads(path.read_text())


def run_tvox(seed: int, timesteps: int, cold: bool, timeout: float, extra=()) -> dict:
    with tempfile.TemporaryDirectory(prefix="ppo_speed_tvox_") as tmp:
        body = Path(tmp) / "biped.json"
        body.write_text(json.dumps(BIPED))
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-c", "from taichi_vox.cli import main; main()", "ppo", "--env", "Walker-v0", "--body", str(body),
               "--timesteps", str(timesteps), "--seeds", str(seed), "--arch", "cpu", "--out", str(out), *extra]
        t0 = time.perf_counter()
        proc, cpu = _run_child(cmd, timeout, env=_tvox_env(cold, tmp))
        wall = time.perf_counter() - t0
        summary = _summary_or_raise(proc, out)
    return {"rc": proc.returncode, "cpu_s": cpu, "eval_return": summary["eval_return"][0], "final_eval_return": summary["final_eval_return"][0],
            "wall_s": wall, "train_seconds": summary["train_seconds"], "eval_seconds": summary["eval_seconds"],
            "setup_seconds": summary["setup_seconds_this_process"], "env_steps_per_s": summary["env_steps_per_s"],
            "num_envs": summary["num_envs"], "timesteps": summary["timesteps"], "cold_compile": cold}


RAW_CHILD = r"""
import json, sys, time
import numpy as np
from taichi_vox.gym.vector import VoxelVectorEnv
bodies, per_body, precision, steps = json.loads(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
env = VoxelVectorEnv("Walker-v0", len(bodies) * per_body, bodies=[np.array(b) for b in bodies for _ in range(per_body)],
                     arch="cpu", precision=precision)
env.reset(seed=0)
rng = np.random.default_rng(0)
for _ in range(5):
    env.step(rng.uniform(0.6, 1.6, env.action_space.shape))
t = time.perf_counter()
for _ in range(steps):
    env.step(rng.uniform(0.6, 1.6, env.action_space.shape))
print("RESULT " + json.dumps({"env_steps_per_s": env.num_envs * steps / (time.perf_counter() - t), "num_envs": env.num_envs}))
"""


def raw_vector_env(bodies, per_body: int, precision: str, steps: int) -> dict:
    proc = subprocess.run([sys.executable, "-c", RAW_CHILD, json.dumps(bodies), str(per_body), precision, str(steps)],
                          capture_output=True, text=True, timeout=1800)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(f"raw VectorEnv child failed: {proc.stderr.strip().splitlines()[-3:]}")
    return json.loads(line[7:])


def run_batch16(seed: int, timeout: float, timesteps: int = BATCH_TIMESTEPS, raw_steps: int = 300) -> dict:
    sys.path.insert(0, str(HERE))
    try:
        from parity_worlds import sample_bodies
    finally:
        sys.path.remove(str(HERE))
    from taichi_vox.learn.config import TVOX_PRESET

    bodies = [np.asarray(b).tolist() for b in sample_bodies(BATCH_BODIES, 17, 17)]
    before = raw_vector_env(bodies, TVOX_PRESET.envs_per_body, TVOX_PRESET.precision, raw_steps)
    with tempfile.TemporaryDirectory(prefix="ppo_speed_batch_") as tmp:
        path = Path(tmp) / "bodies.json"
        path.write_text(json.dumps(bodies))
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-c", "from taichi_vox.cli import main; main()", "ppo", "--env", "Walker-v0", "--bodies", str(path),
               "--timesteps", str(timesteps), "--seeds", str(seed), "--arch", "cpu", "--out", str(out)]
        t0 = time.perf_counter()
        proc, cpu = _run_child(cmd, timeout)
        wall = time.perf_counter() - t0
        summary = _summary_or_raise(proc, out)
    after = raw_vector_env(bodies, TVOX_PRESET.envs_per_body, TVOX_PRESET.precision, raw_steps)
    raw = (before["env_steps_per_s"] + after["env_steps_per_s"]) / 2
    return {"env_steps_per_s": summary["env_steps_per_s"], "num_envs": summary["num_envs"],
            "raw_env_steps_per_s_before": before["env_steps_per_s"], "raw_env_steps_per_s_after": after["env_steps_per_s"],
            "raw_env_steps_per_s": raw, "ratio": summary["env_steps_per_s"] / raw, "wall_s": wall,
            "eval_return": summary["eval_return"], "timesteps": summary["timesteps"], "cpu_s": cpu}


# --------------------------------------------------------------------------- cache and table
def cache_path(cache: Path, part: str, seed: int) -> Path:
    return cache / f"{part}-seed{seed}.json"


def run_part(part: str, seed: int, args) -> dict:
    if part == "sb3-1e4":
        return run_sb3(args.venv, 10_000, seed, args.timeout)
    if part == "sb3-1e5":
        return run_sb3(args.venv, 100_000, seed, args.timeout)
    if part == "tvox":
        return run_tvox(seed, args.tvox_timesteps, args.cold, args.timeout)
    if part == "batch16":
        return run_batch16(seed, args.timeout, args.batch_timesteps, args.raw_steps)
    raise ValueError(part)


def load_results(cache: Path) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {p: [] for p in PARTS}
    for p in PARTS:
        for f in sorted(cache.glob(f"{p}-seed*.json")):
            out[p].append(json.loads(f.read_text()))
    return out


def _median(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(vals) if vals else float("nan")


def table(results: dict[str, list[dict]]) -> str:
    lines = ["| run | seeds | eval return (median; per seed) | deterministic eval (median) | wall s (median; max) "
             "| CPU s (median) | ran at (UTC) |",
             "|---|---|---|---|---|---|---|"]
    labels = {"sb3-1e4": "SB3 on EvoGym 2.0.0, EvoGym defaults, 1e4 timesteps",
              "sb3-1e5": "SB3 on EvoGym 2.0.0, EvoGym defaults, 1e5 timesteps",
              "tvox": f"tvox ppo, taichi_vox defaults, {TVOX_TIMESTEPS:.0e} timesteps"}
    for p, label in labels.items():
        rows = results[p]
        if not rows:
            lines.append(f"| {label} | 0 | not run | | | | |")
            continue
        det_key = "eval_return_deterministic" if p.startswith("sb3") else "eval_return"
        per_seed = ", ".join(f"{r['eval_return']:.3f}" for r in rows)
        lines.append(f"| {label} | {','.join(str(r['seed']) for r in rows)} | {_median(rows, 'eval_return'):.3f}; {per_seed} "
                     f"| {_median(rows, det_key):.3f} | {_median(rows, 'wall_s'):.1f}; {max(r['wall_s'] for r in rows):.1f} "
                     f"| {_median(rows, 'cpu_s'):.1f} | {', '.join(r['ran_at'][11:16] for r in rows)} |")
    tv, s4, s5 = results["tvox"], results["sb3-1e4"], results["sb3-1e5"]
    lines.append("")
    if tv and s5:
        lines.append(f"- median eval return, tvox / SB3 at 1e5: {_median(tv, 'eval_return'):.3f} / "
                     f"{_median(s5, 'eval_return'):.3f} (stochastic eval, EvoGym's callback) and "
                     f"{_median(s5, 'eval_return_deterministic'):.3f} (deterministic): target tvox >= SB3 -> "
                     f"{'met' if _median(tv, 'eval_return') >= _median(s5, 'eval_return') else 'NOT met'}")
    if tv and s4:
        worst = max(r["wall_s"] for r in tv)
        lines.append(f"- wall time, slowest tvox run / median SB3 at 1e4: {worst:.1f} / {_median(s4, 'wall_s'):.1f} s "
                     f"= {worst / _median(s4, 'wall_s'):.2f} (target <= 1 -> "
                     f"{'met' if worst <= _median(s4, 'wall_s') else 'NOT met'})")
    if tv and s4 and all("cpu_s" in r for r in tv + s4):
        worst = max(r["cpu_s"] for r in tv)
        lines.append(f"- CPU time, most costly tvox run / median SB3 at 1e4: {worst:.1f} / {_median(s4, 'cpu_s'):.1f} s "
                     f"= {worst / _median(s4, 'cpu_s'):.2f}")
    if tv and s5:
        lines.append(f"- wall time, median SB3 at 1e5 / median tvox: {_median(s5, 'wall_s'):.1f} / "
                     f"{_median(tv, 'wall_s'):.1f} s = {_median(s5, 'wall_s') / _median(tv, 'wall_s'):.1f}x")
    for r in results["batch16"]:
        lines.append(f"- 16 bodies in one batch ({r['num_envs']} envs, {r['timesteps']} timesteps each): PPO "
                     f"{r['env_steps_per_s']:.0f} env-steps/s vs raw VectorEnv {r['raw_env_steps_per_s']:.0f} "
                     f"(before {r['raw_env_steps_per_s_before']:.0f}, after {r['raw_env_steps_per_s_after']:.0f}) "
                     f"= {100 * r['ratio']:.1f} % (target >= 75 % -> {'met' if r['ratio'] >= 0.75 else 'NOT met'}); "
                     f"median eval return {statistics.median(r['eval_return']):.3f}; wall {r['wall_s']:.0f} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", default=",".join(PARTS) + ",table",
                    help=f"comma-separated: {', '.join(PARTS)}, table (default: all)")
    ap.add_argument("--seeds", default="0,1,2", help="seeds of the sb3 and tvox parts (batch16 uses the first)")
    ap.add_argument("--venv", type=Path, default=DEFAULT_VENV)
    ap.add_argument("--cache", type=Path, default=HERE / "out" / "ppo_speed")
    ap.add_argument("--force", action="store_true", help="rerun parts whose result is cached")
    ap.add_argument("--tvox-timesteps", type=int, default=TVOX_TIMESTEPS)
    ap.add_argument("--batch-timesteps", type=int, default=BATCH_TIMESTEPS, help="batch16: timesteps per body")
    ap.add_argument("--raw-steps", type=int, default=300, help="batch16: steps of each raw VectorEnv measurement")
    ap.add_argument("--cold", action=argparse.BooleanOptionalAction, default=True,
                    help="tvox runs compile the kernels from scratch (fresh Taichi offline cache)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per child run")
    ap.add_argument("--out", type=Path, default=HERE / "out" / "ppo_speed.md")
    args = ap.parse_args(argv)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    unknown = set(parts) - {*PARTS, "table"}
    if unknown:
        ap.error(f"unknown parts: {', '.join(sorted(unknown))}")
    seeds = [int(s) for s in args.seeds.split(",")]
    args.cache.mkdir(parents=True, exist_ok=True)
    for part in (p for p in PARTS if p in parts):
        for seed in (seeds[:1] if part == "batch16" else seeds):
            path = cache_path(args.cache, part, seed)
            if path.exists() and not args.force:
                print(f"{part} seed {seed}: cached ({path})", flush=True)
                continue
            print(f"{part} seed {seed}: running ...", flush=True)
            t0 = time.perf_counter()
            result = {**run_part(part, seed, args), "seed": seed, "part": part,
                      "ran_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(result, indent=2) + "\n")
            os.replace(tmp, path)
            print(f"{part} seed {seed}: done in {time.perf_counter() - t0:.0f} s: "
                  f"{ {k: v for k, v in result.items() if not isinstance(v, list)} }", flush=True)
    if "table" in parts:
        text = table(load_results(args.cache))
        print(text)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("# bench/ppo_speed.py\n\n2 shared vCPUs (6 engineers at once): timings drift by +-20 % or "
                            "more.\n\n" + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
