"""Cost per instance against the world's size: synthetic flat worlds of growing length and
number of movable blocks, and the big EvoGym tasks, with the lazy deck (a movable group is
simulated by an instance only once its robot comes near it; untouched groups follow one shared
recorded trajectory, `kernels.deck`) against the whole deck simulated by every instance (what
scored episodes and the stepping API did before: ``lazy_deck=False`` selects it), measured in
the same process, interleaved.

Usage (from the repository root, with the project's Python)::

    python bench/world_scaling.py                       # N = 64, 100 env steps, 3 rounds
    python bench/world_scaling.py --quick               # fewer worlds, 1 round
    python bench/world_scaling.py --tasks Traverser-v0 --lengths 20,320 --blocks 0,16

What is measured
  * Worlds: ``flat-L-kB``: a fixed floor of L cells with k rigid 2x2 blocks resting on it,
    every 6 cells from x = 16 on (the robot starts at cell 1 and rarely reaches them: the
    cost that grows with the world is what is measured); then each task of ``--tasks``.
  * Bodies: ``bench/parity_worlds.py``'s sampled 5x5 bodies (seed 0), cycled over N.
  * Three modes, each lazy vs whole deck: ``paper`` (the paper's fitness, no read-back:
    `evaluate` on walker/bridge), ``scored`` (a task's reward and terminations in the
    kernel, with the per-object read-back: `evaluate` on a task; on flat-L-kB the read-back
    alone), ``step`` (the stepping API behind the gymnasium VectorEnv: `start` with the task,
    one kernel call per env step with fresh uniform [0.6, 1.6] actions).
  * env-steps/s = N x steps / wall (after a warm-up call that compiles and records the shared
    deck), median over ``--rounds`` rounds in which the two variants alternate; us/inst-step is
    its inverse per instance. The ratio is lazy / whole deck. The results of the two variants
    are compared bit for bit (returns, episode lengths, step outputs): ``same`` in the table.

The machine this runs on is shared and drifts by +-20 % within minutes: only the ratio of two
interleaved columns is meaningful. Output: the table printed and written to ``--out``
(markdown, default ``bench/out/world_scaling.md``).
"""
from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from parity_worlds import sample_bodies  # noqa: E402

DEFAULT_TASKS = "Traverser-v0,Climber-v1,CaveCrawler-v0,BeamSlider-v0,Lifter-v0,Carrier-v0,Walker-v0"


def flat_world(length: int, blocks: int):
    """A fixed floor of `length` cells and `blocks` rigid 2x2 blocks resting on it."""
    from taichi_vox.envs.voxel_object import FIXED, RIGID, build_voxel_object
    from taichi_vox.envs.worlds import make_world

    objects = [("ground", build_voxel_object(np.full((1, length), FIXED), (0, 0)))]
    for k in range(blocks):
        x = 16 + 6 * k
        if x + 2 > length:
            raise ValueError(f"flat-{length}: no room for {blocks} blocks (the last at x = {x})")
        objects.append((f"block_{k}", build_voxel_object(np.full((2, 2), RIGID), (x, 1))))
    return make_world(f"flat-{length}-{blocks}b", objects, (1, 1))


def world_stats(world):
    from taichi_vox.kernels.batch import pack_terrain

    t = pack_terrain(world, 0)
    return world.terrain.n_points, int((~world.terrain.fixed).sum()), len(world.objects), t.n_groups


def measure(world, task, mode, lazy, bodies, steps):
    """(env-steps/s, outputs to compare) of one run of `mode` ('paper', 'scored', 'step')."""
    from taichi_vox.envs.voxel_object import build_voxel_object
    from taichi_vox.kernels.batch import pack_robots
    from taichi_vox.kernels.simulation import FIXED_PLAN, BatchSimulation

    batch = pack_robots([build_voxel_object(body, world.robot_origin) for body in bodies])
    sim = BatchSimulation(batch, world, "f64", "cpu", lazy_deck=lazy)
    if mode == "step":
        rng = np.random.default_rng(0)
        try:
            sim.start(steps, readback=True, task=task)  # the stepping API with the task in the kernel
        except TypeError:
            sim.start(steps, readback=True)  # (a tree whose stepping API computes tasks on the host)
        acts = rng.uniform(0.6, 1.6, size=(steps, len(bodies), sim._actions.shape[2]))
        outs = []
        t0 = time.perf_counter()
        for s in range(steps):
            sim.step(acts[s])
            out = getattr(sim, "step_out", None)
            outs.append(np.array(out, copy=True) if task is not None and out is not None else sim.object_state())
        dt = time.perf_counter() - t0
        return len(bodies) * steps / dt, np.stack(outs), sim
    t0 = time.perf_counter()
    if mode == "paper":
        sim.run(steps, FIXED_PLAN, goal_x=np.inf)
    else:
        sim.run(steps, FIXED_PLAN, readback=True, task=task, goal_x=np.inf)
    dt = time.perf_counter() - t0
    out = np.concatenate([sim.episode_return, sim.istate[:, 0].astype(float), sim.com_trace.reshape(-1)])
    return len(bodies) * steps / dt, out, sim


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--lengths", default="20,80,320,1280")
    ap.add_argument("--blocks", default="0,4,16")
    ap.add_argument("--tasks", default=DEFAULT_TASKS)
    ap.add_argument("--modes", default="paper,scored,step")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(HERE / "out" / "world_scaling.md"))
    args = ap.parse_args(argv)
    if args.quick:
        args.lengths, args.blocks, args.rounds, args.tasks = "20,320", "0,16", 1, "Traverser-v0,Climber-v1"

    from taichi_vox.envs import get_world
    from taichi_vox.evaluation import scoring_task
    from taichi_vox.kernels.runtime import ensure_runtime

    ensure_runtime("cpu")
    base = sample_bodies(8, 0, 17)
    bodies = [base[i % len(base)] for i in range(args.batch)]
    worlds = []
    for L in (int(x) for x in args.lengths.split(",") if x):
        for k in (int(x) for x in args.blocks.split(",") if x):
            if 16 + 6 * k <= L:
                worlds.append((f"flat-{L}-{k}b", flat_world(L, k), None))
    for name in (x for x in args.tasks.split(",") if x):
        worlds.append((name, get_world(name), scoring_task(name)))
    modes = [m for m in args.modes.split(",") if m]

    rows = []
    header = ("world", "points", "movable", "objects", "groups", "mode", "whole deck env-steps/s",
              "lazy env-steps/s", "us/inst-step whole", "us/inst-step lazy", "lazy / whole", "same")
    for name, world, task in worlds:
        pts, mov, objs, groups = world_stats(world)
        for mode in modes:
            if mode == "paper" and task is not None and name != "Walker-v0":
                continue  # tasks are scored by their reward
            measure(world, task, mode, True, bodies[:2], 3)  # compile, record the deck
            measure(world, task, mode, False, bodies[:2], 3)
            rates = {True: [], False: []}
            outs = {}
            for r in range(args.rounds):
                for lazy in ((True, False) if r % 2 == 0 else (False, True)):
                    rate, out, sim = measure(world, task, mode, lazy, bodies, args.steps)
                    rates[lazy].append(rate)
                    outs[lazy] = out
                    if lazy:
                        deck_mode = sim.deck_mode
            same = np.array_equal(outs[True], outs[False], equal_nan=True)
            lz, wh = statistics.median(rates[True]), statistics.median(rates[False])
            row = (name, pts, mov, objs, groups, mode + ("" if deck_mode == 1 or mov == 0 else " (no deck)"),
                   f"{wh:.0f}", f"{lz:.0f}", f"{1e6 / wh:.0f}", f"{1e6 / lz:.0f}", f"{lz / wh:.2f}x",
                   "yes" if same else "NO")
            rows.append(row)
            print(" | ".join(str(x) for x in row), flush=True)
    lines = [f"# Cost against world size ({platform.node()}, {time.strftime('%Y-%m-%d %H:%M')})", "",
             f"N = {args.batch} instances, {args.steps} env steps, median of {args.rounds} interleaved rounds, "
             "CPU f64. Shared machine: compare columns of one row only.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if all(r[-1] == "yes" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
