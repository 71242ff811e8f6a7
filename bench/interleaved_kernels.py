"""Interleaved timing of two source trees' gymnasium steps in one process, and whether they agree.

`paired_kernels.py` alternates fresh processes, one tree each, so each measurement sees the
machine's speed of its own minute (it drifts by +-20-30 % on a shared 2-vCPU VM, and single
pairs came out anywhere from 0.55 to 1.40 for identical kernels). This script loads both
trees into one process -- the base tree's package under another name, sharing the working
tree's Taichi runtime -- builds one `VoxelVectorEnv` of each on the same bodies, and steps
them in alternating blocks of `--block` env steps on the same random actions (A B, then B A,
...). Both see the same minutes, so drift cancels out of the summed ratio, and every step's
observations, rewards and flags of the two trees are compared bit for bit (`identical`: the
kernels compute the same episodes). Run it base against base first: that ratio's distance from
1 is the noise floor of the day::

    git worktree add /tmp/base <commit>
    python bench/interleaved_kernels.py --base /tmp/base --tasks Walker-v0,Carrier-v0

It times only the step, warm; `paired_kernels.py` still measures the compile and the load.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from child_result import run_child  # noqa: E402
from parity_worlds import BIPED  # noqa: E402  (the benches' 5x5 biped)

BASE_PACKAGE = "tvox_interleaved_base"  # the name the base tree's package is imported under

CHILD = r"""
import json, sys, time, warnings
warnings.filterwarnings("ignore")
alias_dir, base_name, task, n, rounds, block, body = sys.argv[1:8]
n, rounds, block, body = int(n), int(rounds), int(block), json.loads(body)
import numpy as np
from taichi_vox.kernels import runtime as new_runtime
from taichi_vox.gym.vector import VoxelVectorEnv as NewEnv
new_runtime.ensure_runtime("cpu")
sys.path.insert(0, alias_dir)
base = __import__(base_name + ".kernels.runtime", fromlist=["_active"])
if not isinstance(getattr(base, "_active", None), dict):
    raise SystemExit("the base tree's kernels.runtime keeps no _active arch: too old for this bench")
base._active["arch"] = "cpu"  # one Taichi runtime: the base tree must not re-initialise it
BaseEnv = __import__(base_name + ".gym.vector", fromlist=["VoxelVectorEnv"]).VoxelVectorEnv
bodies = [np.array(body)] * n
envs = {"base": BaseEnv(task, n, bodies=bodies, arch="cpu", precision="f64"),
        "new": NewEnv(task, n, bodies=bodies, arch="cpu", precision="f64")}
n_act = envs["new"].single_action_space.shape[0]
rng = np.random.default_rng(0)
actions = [rng.uniform(0.6, 1.6, (n, n_act)) for _ in range(rounds * block + 3)]
seconds = {k: 0.0 for k in envs}
outputs_of = {k: [] for k in envs}  # every step's (observations, rewards, terminated, truncated)
ratios = []
for name, env in envs.items():
    env.reset(seed=0)
    for a in actions[:3]:  # warm-up: first calls, page faults
        outputs_of[name].append(env.step(a)[:4])  # fresh arrays: kept, compared after timing
for r in range(rounds):
    took = {}
    for name in (("base", "new") if r % 2 == 0 else ("new", "base")):
        env = envs[name]
        t = time.perf_counter()
        for a in actions[3 + r * block:3 + (r + 1) * block]:
            outputs_of[name].append(env.step(a)[:4])  # fresh arrays: kept, compared after timing
        took[name] = time.perf_counter() - t
        seconds[name] += took[name]
    ratios.append(took["base"] / took["new"])
steps = rounds * block * n
same = all(np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
           for a, b in zip(outputs_of["base"], outputs_of["new"]) for x, y in zip(a, b))
print("RESULT " + json.dumps({"base": steps / seconds["base"], "new": steps / seconds["new"],
                              "ratios": ratios, "identical": bool(same)}))
"""


def run_task(new: Path, task: str, envs: int, rounds: int, block: int, alias_dir: str) -> dict:
    return run_child([sys.executable, "-c", CHILD, alias_dir, BASE_PACKAGE, task, str(envs), str(rounds), str(block),
                      json.dumps(BIPED.tolist())], task, timeout=1800, cwd=new, env=dict(os.environ, PYTHONPATH=str(new)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, type=Path, help="source tree of the baseline (a worktree)")
    ap.add_argument("--new", default=Path("."), type=Path, help="source tree to compare (default: this one)")
    ap.add_argument("--tasks", default="Walker-v0,Carrier-v0")
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=16, help="alternating blocks per tree")
    ap.add_argument("--block", type=int, default=10, help="env steps per block")
    args = ap.parse_args(argv)
    package = args.base.resolve() / "taichi_vox"
    new = args.new.resolve()
    for flag, tree in (("--base", args.base.resolve()), ("--new", new)):
        if not (tree / "taichi_vox" / "__init__.py").is_file():
            ap.error(f"{flag} {tree}: no taichi_vox package there")
    for name, value in (("--envs", args.envs), ("--rounds", args.rounds), ("--block", args.block)):
        if value < 1:
            ap.error(f"{name} must be positive, got {value}")
    rows = []
    with tempfile.TemporaryDirectory() as alias_dir:
        os.symlink(package, os.path.join(alias_dir, BASE_PACKAGE))
        for task in args.tasks.split(","):
            res = run_task(new, task, args.envs, args.rounds, args.block, alias_dir)
            rows.append((task, res))
            print(f"[interleaved] {task}: base {res['base']:.0f}, new {res['new']:.0f} env-steps/s, "
                  f"identical {res['identical']}", flush=True)
    print()
    print(f"| task | base env-steps/s | new env-steps/s | new/base, summed | new/base per round: median [min, max] "
          f"| identical outputs |")
    print("|---|---|---|---|---|---|")
    for task, res in rows:
        q = res["ratios"]
        print(f"| {task} | {res['base']:.0f} | {res['new']:.0f} | {res['new'] / res['base']:.3f} | "
              f"{statistics.median(q):.3f} [{min(q):.3f}, {max(q):.3f}] | {'yes' if res['identical'] else 'NO'} |")
    print(f"\n{args.envs} environments of the 5x5 biped, {args.rounds} rounds of {args.block} env steps per tree, "
          f"uniform [0.6, 1.6] actions, f64, the CPU's threads")
    return 0 if all(res["identical"] for _, res in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
