"""Speed of EvoGym's tutorial walker task (envs/simple_env.py) on taichi_vox against EvoGym 2.0.0, in one run.

    python bench/evogym_custom_task.py [--envs 256] [--steps 200] [--workers 2] [--arch cpu] [--blocks 1]

Rows (env steps per second, random actions in [0.6, 1.6], the tutorial's 5x5 walker body):

* taichi_vox, batched Python task: examples/evogym_tutorial/envs/simple_env_batched.py through
  `EvoTaskVectorEnv` with `--envs` envs (one kernel call per step, reward and observation in
  NumPy over all envs);
* taichi_vox, the same task registered from the kernel's catalogue
  (examples/evogym_tutorial/envs/simple_env_kernel.py, `register_task`) through `VoxelVectorEnv`
  with `--envs` envs: reward and observation computed in the kernel;
* taichi_vox, built-in Walker-v0 (`VoxelVectorEnv`) with `--envs` envs, for reference;
* EvoGym, the tutorial env through ``gymnasium.vector.AsyncVectorEnv`` with `--workers`
  workers (one env per process), in the EvoGym venv, in a child process with a timeout;
* taichi_vox, the single-env port (envs/simple_env.py with its imports changed);
* EvoGym, the tutorial's single env.

Each row steps `--warmup` steps first (untimed: kernel loads, process starts); with `--blocks K` the
three batched rows are timed in turn in K blocks of steps (drift then falls on all three alike).
The table gives each row's ratio against its EvoGym baseline measured in the same run, before and
after the taichi_vox rows (their mean).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "examples" / "evogym_tutorial"
DEFAULT_PYTHON = Path(os.environ.get("TVOX_EVOGYM_VENV", "/work/evogym_venv")) / "bin" / "python"
DEFAULT_TUTORIALS = Path("/work/shared/anchors/evogym-tutorials")
BODY = [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]


def timed_steps(step, sample, steps: int, warmup: int) -> float:
    """Env-step calls per second of `step(sample())` after `warmup` untimed calls."""
    for _ in range(warmup):
        step(sample())
    start = time.perf_counter()
    for _ in range(steps):
        step(sample())
    return steps / (time.perf_counter() - start)


def evogym_child(args) -> None:
    """EvoGym's side (runs in its venv, cwd = the tutorial folder): prints RESULT <json>."""
    import gymnasium as gym

    sys.path.insert(0, str(args.tutorials))
    import envs  # noqa: F401  (EvoGym's tutorial registration: SimpleWalkingEnv-v0, TimeLimit 500)

    body = np.array(BODY)
    rng = np.random.default_rng(0)
    vec = gym.vector.AsyncVectorEnv([lambda: gym.make("SimpleWalkingEnv-v0", body=body)] * args.workers)
    vec.reset(seed=0)
    A = vec.single_action_space.shape[0]
    per_call = timed_steps(vec.step, lambda: rng.uniform(0.6, 1.6, size=(args.workers, A)), args.steps, args.warmup)
    vec.close()
    env = gym.make("SimpleWalkingEnv-v0", body=body)
    env.reset(seed=0)

    def single_step(a):
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()

    single = timed_steps(single_step, lambda: rng.uniform(0.6, 1.6, size=A), args.steps * 5, args.warmup)
    print("RESULT " + json.dumps({"async": per_call * args.workers, "single": single}))


def taichi_rows(args) -> dict:
    import gymnasium as gym

    os.chdir(TUTORIAL)
    sys.path.insert(0, str(TUTORIAL))
    from envs.simple_env import SimpleWalkerEnvClass
    from envs.simple_env_batched import SimpleWalkerBatched
    from envs.simple_env_kernel import SIMPLE_WALKER_KERNEL

    from taichi_vox.evogym_api import EvoTaskVectorEnv
    from taichi_vox.gym.vector import VoxelVectorEnv

    body = np.array(BODY)
    rng = np.random.default_rng(0)
    vectors = {
        "batched": EvoTaskVectorEnv(SimpleWalkerBatched, args.envs, max_episode_steps=500, body=body, arch=args.arch),
        "kernel": VoxelVectorEnv(SIMPLE_WALKER_KERNEL, args.envs, body=body, arch=args.arch),
        "builtin": VoxelVectorEnv("Walker-v0", args.envs, body=body, arch=args.arch),
    }
    seconds = dict.fromkeys(vectors, 0.0)
    for vec in vectors.values():
        vec.reset(seed=0)
    A = vectors["batched"].single_action_space.shape[0]
    per_block = [args.steps // args.blocks + (k < args.steps % args.blocks) for k in range(args.blocks)]
    for k, steps in enumerate(per_block):  # the rows in turn, block by block (one block: one row after another)
        for name, vec in vectors.items():
            rate = timed_steps(vec.step, lambda: rng.uniform(0.6, 1.6, size=(args.envs, A)), steps,
                               args.warmup if k == 0 else 0)
            seconds[name] += steps / rate
    out = {name: args.envs * args.steps / seconds[name] for name in vectors}
    env = gym.wrappers.TimeLimit(SimpleWalkerEnvClass(body), 500)
    env.reset(seed=0)

    def single_step(a):
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()

    out["single"] = timed_steps(single_step, lambda: rng.uniform(0.6, 1.6, size=A), args.steps * 5, args.warmup)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=200, help="timed vector steps per row (single envs: 5x)")
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--blocks", type=int, default=1,
                    help="time the three 256-env rows in turn in this many blocks of steps each (they then see "
                         "the same minutes of a drifting machine; 1: one row after another)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--python", type=Path, default=DEFAULT_PYTHON, help="the EvoGym venv's python")
    ap.add_argument("--tutorials", type=Path, default=DEFAULT_TUTORIALS, help="EvoGym's tutorials folder")
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--evogym-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if not 1 <= args.blocks <= args.steps:
        ap.error(f"--blocks must be between 1 and --steps ({args.steps}), got {args.blocks}")
    if args.evogym_child:
        evogym_child(args)
        return 0
    def run_evogym() -> dict:
        proc = subprocess.run([str(args.python), str(Path(__file__).resolve()), "--evogym-child", "--steps",
                               str(args.steps), "--warmup", str(args.warmup), "--workers", str(args.workers),
                               "--tutorials", str(args.tutorials.resolve())],
                              cwd=TUTORIAL, capture_output=True, text=True, timeout=args.timeout)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
        if not lines:
            raise RuntimeError(f"EvoGym child failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
        return json.loads(lines[-1][len("RESULT "):])

    before = run_evogym()
    ours = taichi_rows(args)
    after = run_evogym()  # EvoGym before and after: the machine's load drifts (other jobs share it)
    evogym = {k: (before[k] + after[k]) / 2 for k in before}
    print(f"EvoGym before / after: AsyncVectorEnv {before['async']:,.0f} / {after['async']:,.0f}, "
          f"single {before['single']:,.0f} / {after['single']:,.0f} env steps/s; load average "
          f"{' / '.join(f'{v:.2f}' for v in os.getloadavg())}")
    rows = [
        (f"taichi_vox batched Python task ({args.envs} envs, EvoTaskVectorEnv)", ours["batched"], evogym["async"],
         f"EvoGym AsyncVectorEnv, {args.workers} workers"),
        (f"taichi_vox kernel-registered task ({args.envs} envs, register_task)", ours["kernel"], evogym["async"],
         f"EvoGym AsyncVectorEnv, {args.workers} workers"),
        (f"taichi_vox built-in Walker-v0 ({args.envs} envs, VoxelVectorEnv)", ours["builtin"], evogym["async"],
         f"EvoGym AsyncVectorEnv, {args.workers} workers"),
        ("taichi_vox single-env port", ours["single"], evogym["single"], "EvoGym single env"),
    ]
    print(f"| row | env steps/s | baseline | baseline env steps/s | ratio |\n|---|---:|---|---:|---:|")
    for name, value, base, base_name in rows:
        print(f"| {name} | {value:,.0f} | {base_name} | {base:,.0f} | {value / base:.1f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
