"""Evaluations per second on every task the kernel scores: whole scored episodes, as evolution
runs them (``taichi_vox.evaluate`` of one batch), next to EvoGym 2.0.0 running the same episodes
through its gymnasium envs, measured in the same run.

Usage (from the repository root, with the project's Python)::

    python bench/task_evaluations.py                      # every kernel-scored task, batch 102
    python bench/task_evaluations.py --tasks Climber-v0,Carrier-v0 --batch 256
    python bench/task_evaluations.py --quick              # 4 tasks, batch 34 (a few minutes)

What is measured
  * Bodies: ``bench/parity_worlds.py``'s sampled 5x5 bodies (EvoGym's ``sample_robot`` weights,
    seed ``--seed``), cycled over the batch; each task places them at its robot cell.
  * Controllers: the fixed 0.6 / 1.6 alternation, and the modular MLP with random weights
    (``get_controller('modular').init_weights``, seed ``--seed``), one set per body.
  * An evaluation is one whole episode of the task, scored: until the task terminates or its
    EvoGym episode limit (the default of ``tvox evolve`` on that task).
  * taichi_vox: ``evaluate(bodies, env=task, controller=...)`` of ``--batch`` robots on the CPU
    in f64, timed after a one-robot call of the same task (which compiles or loads the kernels
    and records the world's shared trajectory, once per process / world); evaluations/s =
    batch / wall.
  * EvoGym: ``--evogym-rollouts`` of those episodes (the first bodies of the batch, same weights)
    through ``bench/evogym_champion_oracle.py`` (``gymnasium.make(task, body=...)``, one child
    process per episode, env creation included, as an evolutionary run pays it), ``--workers``
    at a time (default 2, the cores of the development VM); evaluations/s = rollouts / wall,
    measured right after the task's taichi_vox rows (this VM drifts by +-20 % within minutes).
  * Mean episode length and return over EvoGym's bodies on both sides, to show the same work was
    done, and env-steps/s on both sides (where a task ends episodes early, EvoGym's few bodies
    are not the batch's mix of episode lengths: the env-steps ratio is then the like-for-like
    one). Whole episodes of contact dynamics differ between the simulators;
    ``bench/parity_tasks.py`` holds the parity.

Output: a markdown table printed and written to ``--out`` (default
``bench/out/task_evaluations.md``), rewritten after every task (marked PARTIAL until done).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

# first: puts this checkout's taichi_vox (not whichever one is installed) on sys.path
from rescore_champions import DEFAULT_VENV, HERE, run_champion_oracle  # noqa: E402
from parity_worlds import markdown, print_table, sample_bodies, venv_python  # noqa: E402

QUICK_TASKS = ("Walker-v0", "Climber-v0", "Carrier-v0", "UpStepper-v0")
CONTROLLERS = ("fixed", "modular")


def log(msg: str) -> None:
    print(f"[task_evaluations] {msg}", file=sys.stderr, flush=True)


def modular_weights(n: int, seed: int):
    import torch

    from taichi_vox.controllers import get_controller

    return get_controller("modular").init_weights(n, torch.Generator().manual_seed(seed)).double()


def measure_task(task: str, bodies, weights, args, py: Path) -> list[dict]:
    import taichi_vox as tv
    from taichi_vox.evaluation import default_steps

    steps = default_steps(task)
    out = []
    for controller in args.controllers:
        kw = {"weights": weights} if controller == "modular" else {}
        warm = {"weights": weights[:1]} if controller == "modular" else {}
        t0 = time.perf_counter()  # one robot: compiles / loads the kernels, records the world's trajectory
        tv.evaluate(bodies[:1], env=task, controller=controller, steps=steps, arch="cpu", precision="f64", **warm)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = tv.evaluate(bodies, env=task, controller=controller, steps=steps, arch="cpu", precision="f64", **kw)
        wall = time.perf_counter() - t0
        k = min(args.evogym_rollouts, len(bodies))
        rows = [dict(task=task, body=bodies[i], steps=steps, controller=controller,
                     weights=weights[i].numpy() if controller == "modular" else np.zeros(0),
                     fitness_kind="return", label=f"{controller}/body{i}") for i in range(k)]
        evo = run_champion_oracle(py, rows, args.workers, args.timeout, tag="task_evaluations")
        ok = evo["status"] == "ok"
        out.append(dict(
            task=task, controller=controller, limit=steps, batch=len(bodies), first_s=first, wall_s=wall,
            tv_eval_s=len(bodies) / wall, tv_env_steps_s=float(res.steps.sum()) / wall,
            tv_mean_len=float(res.steps[:k].mean()), evo_n=int(ok.sum()), evo_failed=int((~ok).sum()),
            evo_eval_s=int(ok.sum()) / float(evo["wall_s"]) if ok.any() else np.nan,
            evo_env_steps_s=float(evo["steps_done"][ok].sum()) / float(evo["wall_s"]) if ok.any() else np.nan,
            evo_mean_len=float(evo["steps_done"][ok].mean()) if ok.any() else np.nan,
            tv_mean_return=float(np.mean(res.fitness[:k])),
            evo_mean_return=float(np.nanmean(evo["fitness"])) if ok.any() else np.nan,
        ))
        r = out[-1]
        log(f"{task} {controller}: taichi_vox {r['tv_eval_s']:.1f} eval/s (first call {first:.1f} s), "
            f"EvoGym {r['evo_eval_s']:.2f} eval/s")
    return out


def table(results: list[dict]) -> list[list[str]]:
    head = ["task", "controller", "episode limit", "taichi_vox eval/s", "EvoGym eval/s", "ratio",
            "env-steps/s taichi_vox / EvoGym", "ratio (env steps)", "mean length, EvoGym's bodies: tv / EvoGym",
            "mean return, EvoGym's bodies: tv / EvoGym", "first call (s)"]
    rows = [head]
    for r in results:
        ratio = r["tv_eval_s"] / r["evo_eval_s"] if r["evo_eval_s"] == r["evo_eval_s"] else np.nan
        step_ratio = r["tv_env_steps_s"] / r["evo_env_steps_s"] if r["evo_env_steps_s"] == r["evo_env_steps_s"] else np.nan
        rows.append([r["task"], r["controller"], str(r["limit"]), f"{r['tv_eval_s']:.1f}",
                     f"{r['evo_eval_s']:.2f}" + (f" ({r['evo_failed']} failed)" if r["evo_failed"] else ""),
                     f"{ratio:.1f}x", f"{r['tv_env_steps_s']:,.0f} / {r['evo_env_steps_s']:,.0f}", f"{step_ratio:.1f}x",
                     f"{r['tv_mean_len']:.0f} / {r['evo_mean_len']:.0f}",
                     f"{r['tv_mean_return']:.3f} / {r['evo_mean_return']:.3f}", f"{r['first_s']:.1f}"])
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", default="all", help="'all' (every kernel-scored task) or comma-separated ids")
    ap.add_argument("--controllers", default="fixed,modular")
    ap.add_argument("--batch", type=int, default=102, help="robots per evaluate call (default 102: the study's "
                    "6 seeds x 17 robots per generation)")
    ap.add_argument("--n-bodies", type=int, default=16, help="distinct sampled bodies, cycled over the batch")
    ap.add_argument("--evogym-rollouts", type=int, default=6, help="EvoGym episodes per task x controller")
    ap.add_argument("--workers", type=int, default=2, help="EvoGym child processes at a time")
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--venv", type=Path, default=Path(DEFAULT_VENV))
    ap.add_argument("--quick", action="store_true", help=f"tasks {','.join(QUICK_TASKS)}, batch 34")
    ap.add_argument("--out", type=Path, default=HERE / "out" / "task_evaluations.md")
    args = ap.parse_args(argv)
    args.controllers = [c for c in args.controllers.split(",") if c]
    if any(c not in CONTROLLERS for c in args.controllers):
        ap.error(f"--controllers: expected some of {', '.join(CONTROLLERS)}")
    from taichi_vox.kernels.rewards import FUSED_TASKS

    if args.quick:
        tasks, args.batch = list(QUICK_TASKS), 34
    elif args.tasks == "all":
        tasks = list(FUSED_TASKS)
    else:
        tasks = [t for t in args.tasks.split(",") if t]
    bad = [t for t in tasks if t not in FUSED_TASKS]
    if bad:
        ap.error(f"not scored in the kernel: {', '.join(bad)}; valid: {', '.join(FUSED_TASKS)}")
    py = venv_python(args.venv)
    distinct = sample_bodies(args.n_bodies, args.seed, 13)
    bodies = [distinct[i % len(distinct)] for i in range(args.batch)]
    weights = modular_weights(args.batch, args.seed)
    meta = [f"`python bench/task_evaluations.py {' '.join(argv if argv is not None else sys.argv[1:])}`, "
            f"{time.strftime('%Y-%m-%d %H:%M')}, {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} CPUs; taichi_vox batch {args.batch} on the CPU (f64); EvoGym 2.0.0, "
            f"{args.evogym_rollouts} episodes per row in {args.workers} worker processes."]
    results, t0 = [], time.perf_counter()
    for i, task in enumerate(tasks):
        results += measure_task(task, bodies, weights, args, py)
        partial = "" if i == len(tasks) - 1 else " (PARTIAL)"
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(markdown(f"Evaluations per second per task{partial}", meta, table(results), [
            "ratio = taichi_vox eval/s / EvoGym eval/s, both on the same cores. EvoGym runs the first bodies "
            "of the batch only: where a task ends episodes early, its episode mix differs from the batch's, and "
            "the env-steps ratio is the like-for-like one.",
            "taichi_vox timed after a one-robot warm-up call ('first call': compiling or loading the kernels "
            "(first task only) and recording the world's shared trajectory)."]))
    print_table(table(results))
    for key, what in (("eval_s", "evaluations/s"), ("env_steps_s", "env-steps/s")):
        ratios = [r[f"tv_{key}"] / r[f"evo_{key}"] for r in results if r[f"evo_{key}"] == r[f"evo_{key}"]]
        if ratios:
            print(f"{what} ratio: median {np.median(ratios):.1f}x, min {min(ratios):.1f}x, "
                  f"max {max(ratios):.1f}x over {len(ratios)} rows")
    print(f"{time.perf_counter() - t0:.0f} s")
    log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
