"""Interleaved timing of two source trees' gymnasium steps (or `evaluate` calls, `--evaluate`) in one
process, and whether they agree.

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

With `--evaluate` each round is one `evaluate` of the same sampled bodies per tree, compared by
fitness and episode length. It times warm kernels only; `paired_kernels.py` still measures the
compile and the load.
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

PREAMBLE = r"""
import json, sys, time, warnings
warnings.filterwarnings("ignore")
alias_dir, base_name, task, n, rounds, block, body, base_fast_math = sys.argv[1:9]
n, rounds, block, body, base_fast_math = int(n), int(rounds), int(block), json.loads(body), base_fast_math == "1"
from taichi.lang import impl
def compiling(name):
    # kernels compile at their first call: the base tree's with fast math when asked (the
    # setting is read at compile time), the new tree's as its runtime says (off)
    impl.current_cfg().fast_math = base_fast_math and name == "base"
import numpy as np
from taichi_vox.kernels import runtime as new_runtime
new_runtime.ensure_runtime("cpu")
sys.path.insert(0, alias_dir)
base = __import__(base_name + ".kernels.runtime", fromlist=["_active"])
if not isinstance(getattr(base, "_active", None), dict):
    raise SystemExit("the base tree's kernels.runtime keeps no _active arch: too old for this bench")
base._active["arch"] = "cpu"  # one Taichi runtime: the base tree must not re-initialise it
def report(steps, seconds, ratios, same):
    print("RESULT " + json.dumps({"base": steps["base"] / seconds["base"], "new": steps["new"] / seconds["new"],
                                  "ratios": ratios, "identical": bool(same)}))
"""

CHILD = PREAMBLE + r"""
from taichi_vox.gym.vector import VoxelVectorEnv as NewEnv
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
    compiling(name)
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
same = all(np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
           for a, b in zip(outputs_of["base"], outputs_of["new"]) for x, y in zip(a, b))
report({k: rounds * block * n for k in envs}, seconds, ratios, same)
"""

# --evaluate: `evaluate` of n sampled 5x5 bodies (the fixed controller) for `block` env steps per round
EVALUATE_CHILD = PREAMBLE + r"""
from taichi_vox.evaluation import evaluate as new_evaluate
evaluators = {"base": __import__(base_name + ".evaluation", fromlist=["evaluate"]).evaluate, "new": new_evaluate}
rng = np.random.default_rng(0)
bodies = []
while len(bodies) < n:
    candidate = rng.choice(5, size=(5, 5))
    try:
        new_evaluate([candidate], env=task, steps=1, arch="cpu")
    except ValueError:  # not a valid robot
        continue
    bodies.append(candidate)
for name, f in evaluators.items():
    compiling(name)
    f(bodies[:2], env=task, steps=2, arch="cpu")  # compile or load, and the lazy deck's recording
compiling("new")
seconds = {k: 0.0 for k in evaluators}
steps = {k: 0 for k in evaluators}
ratios, same = [], True
for r in range(rounds):
    took, res = {}, {}
    for name in (("base", "new") if r % 2 == 0 else ("new", "base")):
        t = time.perf_counter()
        res[name] = evaluators[name](bodies, env=task, steps=block, arch="cpu")
        took[name] = time.perf_counter() - t
        seconds[name] += took[name]
        steps[name] += int(res[name].steps.sum())
    same &= (np.array_equal(res["base"].fitness, res["new"].fitness, equal_nan=True)
             and np.array_equal(res["base"].steps, res["new"].steps))
    ratios.append((res["new"].steps.sum() / took["new"]) / (res["base"].steps.sum() / took["base"]))
report(steps, seconds, ratios, same)
"""


def run_task(new: Path, task: str, envs: int, rounds: int, block: int, alias_dir: str, evaluate: bool,
             base_fast_math: bool = False) -> dict:
    return run_child([sys.executable, "-c", EVALUATE_CHILD if evaluate else CHILD, alias_dir, BASE_PACKAGE, task,
                      str(envs), str(rounds), str(block), json.dumps(BIPED.tolist()), "1" if base_fast_math else "0"],
                     task, timeout=1800, cwd=new, env=dict(os.environ, PYTHONPATH=str(new)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, type=Path, help="source tree of the baseline (a worktree)")
    ap.add_argument("--new", default=Path("."), type=Path, help="source tree to compare (default: this one)")
    ap.add_argument("--evaluate", action="store_true",
                    help="time `evaluate` of --envs sampled 5x5 bodies (episodes of --block steps) instead of "
                         "gymnasium steps of the biped")
    ap.add_argument("--tasks", default=None, help="gymnasium task ids (default Walker-v0,Carrier-v0), or with "
                                                  "--evaluate worlds / task ids (default walker,bridge)")
    ap.add_argument("--envs", type=int, default=None, help="environments or bodies (default 64; 256 with --evaluate)")
    ap.add_argument("--rounds", type=int, default=16, help="alternating blocks per tree")
    ap.add_argument("--base-fast-math", action="store_true",
                    help="compile the base tree's kernels with Taichi's fast math (as before the deterministic "
                         "build turned it off), the new tree's without: the whole cost of determinism")
    ap.add_argument("--block", type=int, default=None, help="env steps per block (default 10; 100 with --evaluate)")
    args = ap.parse_args(argv)
    tasks = args.tasks or ("walker,bridge" if args.evaluate else "Walker-v0,Carrier-v0")
    args.envs = args.envs if args.envs is not None else (256 if args.evaluate else 64)
    args.block = args.block if args.block is not None else (100 if args.evaluate else 10)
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
        for task in tasks.split(","):
            res = run_task(new, task, args.envs, args.rounds, args.block, alias_dir, args.evaluate, args.base_fast_math)
            rows.append((task, res))
            print(f"[interleaved] {task}: base {res['base']:.0f}, new {res['new']:.0f} env-steps/s, "
                  f"identical {res['identical']}", flush=True)
    print()
    print(f"| task or world | base env-steps/s | new env-steps/s | new/base, summed | new/base per round: median [min, max] "
          f"| identical outputs |")
    print("|---|---|---|---|---|---|")
    for task, res in rows:
        q = res["ratios"]
        print(f"| {task} | {res['base']:.0f} | {res['new']:.0f} | {res['new'] / res['base']:.3f} | "
              f"{statistics.median(q):.3f} [{min(q):.3f}, {max(q):.3f}] | {'yes' if res['identical'] else 'NO'} |")
    what = (f"`evaluate` of {args.envs} sampled 5x5 bodies, fixed controller, episodes of {args.block} env steps"
            if args.evaluate else f"{args.envs} environments of the 5x5 biped, blocks of {args.block} env steps, "
                                  f"uniform [0.6, 1.6] actions")
    print(f"\n{what}; {args.rounds} rounds per tree, f64, the CPU's threads")
    return 0 if all(res["identical"] for _, res in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
