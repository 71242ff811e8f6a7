"""Landscape throughput: body-generations per hour of `tvox landscape` against EvoGym 2.0.0.

Usage (from the repository root)::

    python bench/landscape_throughput.py                      # small: 2 EvoGym bodies, 2 generations
    python bench/landscape_throughput.py --tv-bodies 2,16,64 --evogym-bodies 2 --generations 2

The same per-body protocol on both sides: `taichi_vox.evo.landscape.run_landscape` (controller-only
AFPO of a frozen 3x3 Walker-v0 body: 16 parents, one random controller a generation, N(0, 0.1)
weight mutation, 500-step episodes, the modular controller), sampled bodies of the 3x3 box
(`--seed`). Only the evaluator differs:

  * taichi_vox: one `taichi_vox.evaluate` call per generation for every body of the chunk
    (17 x bodies robots per kernel call), on this machine's CPU (`--arch`); the kernels are
    compiled before the clock starts.
  * EvoGym 2.0.0: the same call handed to `bench/evogym_oracle.py` in the EvoGym venv
    (`--venv`, TVOX_EVOGYM_VENV, /work/evogym_venv), one child process per generation's rollout
    batch with a timeout, `--workers` (2) rollout processes, env creation included (what an
    evolutionary run pays per evaluation), the modular MLP evaluated in numpy from the robot's
    points.

A body-generation is one evaluated generation of one body's controller evolution (16 episodes
for generation 0, 17 after). The study's protocol is 300 of them per body (generations 0..299).
Reported: wall seconds, body-generations per hour, episodes per second, the ratio to EvoGym, and
from the taichi_vox row with the most bodies the cost of one body-generation and what fits in
`--budget-min` minutes. Check: generation 0 evaluates the same initial controllers on the same
bodies on both sides, so its best fitness agrees (max |difference| reported).

Output: a table on stdout and ``bench/out/landscape_throughput.md``.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

# first: puts this checkout's taichi_vox (not whichever one is installed) on sys.path
from rescore_champions import DEFAULT_VENV, HERE  # noqa: E402
from parity_worlds import markdown, print_table, venv_python  # noqa: E402

ORACLE = HERE / "evogym_oracle.py"
ROLLOUT_TIMEOUT_S = 60.0  # one 500-step 3x3 rollout takes about 2-3 s in EvoGym here


def log(msg: str) -> None:
    print(f"[landscape_throughput] {msg}", file=sys.stderr, flush=True)


class EvoGymEvaluate:
    """`run_evolution`'s evaluate, answered by EvoGym 2.0.0: one oracle child per call."""

    def __init__(self, py: Path, workers: int, tmp: Path):
        self.py, self.workers, self.tmp, self.calls = py, workers, tmp, 0

    def __call__(self, bodies, env, controller, steps, arch, precision, weights=None):
        if controller != "modular":
            raise ValueError("the EvoGym oracle drives the modular controller only")
        self.calls += 1
        job, result = self.tmp / f"job{self.calls}.npz", self.tmp / f"result{self.calls}.npz"
        np.savez(job, bodies=np.stack([np.asarray(b, dtype=np.int64) for b in bodies]), env=np.array(env),
                 steps=np.array(int(steps)), weights=np.asarray(weights, dtype=np.float64))
        timeout = 60.0 + ROLLOUT_TIMEOUT_S * -(-len(bodies) // self.workers)
        proc = subprocess.run([str(self.py), str(ORACLE), str(job), str(result), "--workers", str(self.workers)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=timeout)
        if proc.returncode != 0:
            raise RuntimeError(f"EvoGym oracle failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
        with np.load(result) as z:
            return SimpleNamespace(fitness=np.asarray(z["fitness"], dtype=np.float64))


def measure(side: str, bodies: int, args, evaluate=None) -> dict:
    from taichi_vox.evo.landscape import LandscapePlan, evaluations_per_body, run_landscape
    from taichi_vox.evo.storage import LandscapeDir

    plan = LandscapePlan(env="walker", size=3, controller="modular", generations=args.generations,
                         steps=args.steps, sample=bodies, seed=args.seed, chunk_size=bodies)
    with tempfile.TemporaryDirectory(prefix="landscape_bench_") as tmp:
        t0 = time.perf_counter()
        run_landscape(plan, Path(tmp) / "out", arch=args.arch, checkpoint_every=args.generations + 1,
                      evaluate=evaluate)
        wall = time.perf_counter() - t0
        frame = LandscapeDir(Path(tmp) / "out").read()
    body_gens = bodies * (args.generations + 1)
    episodes = bodies * evaluations_per_body(args.generations)
    log(f"{side}: {bodies} bodies x {args.generations + 1} generations in {wall:.1f} s")
    return {"side": side, "bodies": bodies, "wall": wall, "body_gens": body_gens, "episodes": episodes,
            "per_hour": body_gens / wall * 3600, "episodes_per_s": episodes / wall,
            "gen0": frame[frame.generation == 0].set_index("body_id")["best_fitness"]}


def warm_up(arch: str) -> None:
    """Compile the kernels (one robot, one step) so the clock measures running, not compiling."""
    import torch

    import taichi_vox as tv
    from taichi_vox.controllers import get_controller

    body = np.array([[0, 0, 0], [3, 3, 3], [3, 0, 3]])
    w = get_controller("modular").init_weights(1, torch.Generator().manual_seed(0))
    tv.evaluate([body], env="walker", controller="modular", weights=w, steps=1, arch=arch)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tv-bodies", default="2,16", help="taichi_vox chunk sizes to time (comma list)")
    ap.add_argument("--evogym-bodies", type=int, default=2, help="bodies EvoGym evolves (0: skip EvoGym)")
    ap.add_argument("--generations", type=int, default=2, help="AFPO generations after the initial one")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0, help="seed of the body sample")
    ap.add_argument("--workers", type=int, default=2, help="EvoGym rollout processes")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--budget-min", type=float, default=20.0, help="budget to size the study for (minutes)")
    ap.add_argument("--venv", type=Path, default=Path(DEFAULT_VENV))
    ap.add_argument("--out-dir", type=Path, default=HERE / "out")
    args = ap.parse_args(argv)

    warm_up(args.arch)
    rows = [measure("taichi_vox", int(n), args) for n in args.tv_bodies.split(",")]
    evo = None
    if args.evogym_bodies > 0:
        py = venv_python(args.venv)
        with tempfile.TemporaryDirectory(prefix="landscape_evogym_") as tmp:
            evo = measure(f"EvoGym 2.0.0 ({args.workers} processes)", args.evogym_bodies, args,
                          EvoGymEvaluate(py, args.workers, Path(tmp)))
        rows.append(evo)

    table = [["side", "bodies", "body-generations", "episodes", "wall s", "body-generations/h", "episodes/s",
              "ratio vs EvoGym"]]
    for r in rows:
        ratio = f"{r['per_hour'] / evo['per_hour']:.2f}x" if evo is not None else "-"
        table.append([r["side"], str(r["bodies"]), str(r["body_gens"]), str(r["episodes"]), f"{r['wall']:.1f}",
                      f"{r['per_hour']:,.0f}", f"{r['episodes_per_s']:.2f}", ratio])
    print_table(table)

    notes = []
    if evo is not None:
        same = rows[0]["gen0"].index.intersection(evo["gen0"].index)
        diff = float(np.max(np.abs(rows[0]["gen0"][same] - evo["gen0"][same]))) if len(same) else float("nan")
        notes.append(f"generation 0 (the same initial controllers on the same {len(same)} bodies): best fitness "
                     f"max |taichi_vox - EvoGym| = {diff:.3g}")
    best = max(rows[:-1] if evo is not None else rows, key=lambda r: r["bodies"])
    cost = best["wall"] / best["body_gens"]
    budget = args.budget_min * 60.0
    fits = int(budget / cost)
    notes.append(f"cost per body-generation (taichi_vox, chunk of {best['bodies']}): {cost:.2f} s, so "
                 f"{args.budget_min:g} min hold {fits:,} body-generations: " + ", ".join(
                     f"{fits / (g + 1):,.1f} bodies x {g + 1} generations" for g in (299, 99, 49, 19)))
    notes.append("the machine is shared with other work: timings drift (about +-20 %); both sides ran in "
                 "this one process, one after the other")
    for n in notes:
        print(n)
    meta = [f"{platform.machine()}, {os.cpu_count()} CPUs, load avg {os.getloadavg()[0]:.2f}; "
            f"{time.strftime('%Y-%m-%dT%H:%M:%S')}",
            f"command: python bench/landscape_throughput.py {' '.join(argv if argv is not None else sys.argv[1:])}"]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    out = args.out_dir / "landscape_throughput.md"
    out.write_text(markdown("Landscape throughput (3x3 Walker-v0, modular, controller-only AFPO)", meta, table, notes))
    log(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
