"""Paired timing of two source trees of taichi_vox: cold compile, warm load and throughput.

This machine's speed drifts by +-20 % within minutes, so two kernels are only compared in
alternating runs (A B, then B A, ...), each in a fresh process, and the table reports the
median of the per-pair ratios. Typical use, comparing a commit with the working tree::

    git worktree add /tmp/base <commit>
    python bench/paired_kernels.py --base /tmp/base --new . --rounds 3

Per run: a fresh Taichi offline cache for the cold compile (the first kernel call, f64,
including compilation), then in the same process a second, cached process-level load is
measured in a separate run with the cache kept (warm load: first call in a new process with
the cache filled), and throughput as env steps per second of `--batch` sampled 5x5 bodies
over `--steps` env steps with the fixed controller.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from child_result import run_child  # noqa: E402

CHILD = r"""
import json, os, sys, time
import numpy as np
t0 = time.perf_counter()
from taichi_vox.evaluation import evaluate
from taichi_vox.kernels.runtime import ensure_runtime
ensure_runtime("cpu")
t_init = time.perf_counter()
body = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
evaluate([body], env=sys.argv[1], steps=1, arch="cpu")
t_first = time.perf_counter()
out = {"load_s": t_first - t_init}
if int(sys.argv[2]) > 0:
    rng = np.random.default_rng(0)
    bodies = []
    while len(bodies) < int(sys.argv[2]):
        b = rng.choice([0, 1, 2, 3, 4], size=(5, 5), p=[0.2, 0.2, 0.2, 0.2, 0.2])
        try:
            evaluate([b], env=sys.argv[1], steps=1, arch="cpu")
        except ValueError:
            continue
        bodies.append(b)
    evaluate(bodies[:2], env=sys.argv[1], steps=2, arch="cpu")  # the lazy deck's recording, once
    t = time.perf_counter()
    res = evaluate(bodies, env=sys.argv[1], steps=int(sys.argv[3]), arch="cpu")
    wall = time.perf_counter() - t
    out["steps_per_s"] = float(res.steps.sum()) / wall
print("RESULT " + json.dumps(out))
"""


def run(tree: Path, world: str, batch: int, steps: int, cache: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree.resolve()), TI_OFFLINE_CACHE_FILE_PATH=cache)
    return run_child([sys.executable, "-c", CHILD, world, str(batch), str(steps)], f"run in {tree}", env=env,
                     timeout=1200)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, type=Path, help="source tree of the baseline")
    ap.add_argument("--new", required=True, type=Path, help="source tree to compare")
    ap.add_argument("--worlds", default="walker,bridge")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3, help="alternating pairs per world")
    args = ap.parse_args(argv)
    trees = {"base": args.base, "new": args.new}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for world in args.worlds.split(","):
            rec = {k: {"cold": [], "warm": [], "tput": []} for k in trees}
            for r in range(args.rounds):
                order = ("base", "new") if r % 2 == 0 else ("new", "base")
                for name in order:
                    cache = os.path.join(tmp, f"{name}-{world}-{r}")
                    cold = run(trees[name], world, 0, 0, cache)  # empty cache: compile
                    warm = run(trees[name], world, args.batch, args.steps, cache)
                    rec[name]["cold"].append(cold["load_s"])
                    rec[name]["warm"].append(warm["load_s"])
                    rec[name]["tput"].append(warm["steps_per_s"])
                    print(f"[paired] {world} round {r} {name}: cold {cold['load_s']:.2f} s, warm "
                          f"{warm['load_s']:.2f} s, {warm['steps_per_s']:.0f} env-steps/s", flush=True)
            ratios = [n / b for n, b in zip(rec["new"]["tput"], rec["base"]["tput"])]
            rows.append((world, rec, statistics.median(ratios)))
    print()
    print(f"| world | tree | cold compile s (median) | warm load s (median) | env-steps/s at batch {args.batch} "
          f"(median) | new/base throughput, median of {args.rounds} pairs |")
    print("|---|---|---|---|---|---|")
    for world, rec, ratio in rows:
        for name in trees:
            r = rec[name]
            print(f"| {world} | {name} | {statistics.median(r['cold']):.2f} | {statistics.median(r['warm']):.2f} | "
                  f"{statistics.median(r['tput']):.0f} | {f'{ratio:.3f}' if name == 'new' else ''} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
