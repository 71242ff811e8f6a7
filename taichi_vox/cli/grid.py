"""`tvox grid`: the paper's whole protocol in one resumable command."""
from __future__ import annotations

from pathlib import Path

import click

from .options import (SCORING_RULE, arch_option, checkpoint_every_option, env_module_option, env_module_worker_setup,
                      fail, out_option, population_option, precision_option, seeds_option, steps_option)
from .progress import ProgressLine, graceful_interrupt


@click.command()
@env_module_option(help="A Python file (tasks.py) or module (my_pkg.tasks) that defines tasks with "
                        "taichi_vox.register_task: their ids then name settings (MyTask-v0:5), and on Ray every "
                        "worker imports it before its group (repeatable). Each run's config.json records it.")
@click.option("--settings", default="W5,W7,B5,B7", show_default=True,
              help="Comma-separated settings: the paper's (W=walker, B=bridge, then a body size in 3..10: W5; the "
                   "paper ran 5 and 7), an EvoGym task id, a colon and a size its world holds (Climber-v0:5; "
                   "Walker-v0:5 is W5), or a task of --env-module's the same way. " + SCORING_RULE + ".")
@click.option("--controllers", default="fixed,modular", show_default=True, help="Comma-separated co-optimised controllers.")
@click.option("--algorithms", default="afpo", show_default=True,
              help="Comma-separated search strategies, one more grid axis: afpo, innovation-protection, map-elites, ga "
                   "(co-optimisation groups of other algorithms than afpo go to coopt/{experiment}-{algorithm}).")
@seeds_option(help="Seeds per setting x controller, e.g. 1-10.")
@click.option("--generations", type=click.IntRange(1), default=10000, show_default=True, help="Co-optimisation generations.")
@click.option("--retrain-generations", type=click.IntRange(1), default=None,
              help="Retraining generations [default: half of --generations, at least 1; the paper's 5000].")
@out_option("runs/grid", "Grid directory (grid.json, stages, report.md).")
@click.option("--ray-address", default=None, help="Run each setting x controller group as a Ray task on this cluster ('auto', an address, or 'local' for a local Ray).")
@click.option("--max-parallel", type=click.IntRange(1), default=None, help="At most this many groups at once on Ray.")
@population_option(help="AFPO population.")
@steps_option(help="Episode length in env steps for every setting [default: 500 for the paper's settings, the task's EvoGym limit for a task setting].")
@arch_option()
@precision_option()
@checkpoint_every_option()
@click.option("--gpu-per-task/--no-gpu-per-task", default=False, show_default=True, help="On Ray, give each group one GPU instead of one CPU.")
def grid(settings, controllers, algorithms, seeds, generations, retrain_generations, out, ray_address, max_parallel,
         population, steps, arch, precision, checkpoint_every, gpu_per_task):
    """The whole paper: co-optimisation, retraining, fixed-on-modular, figures and report.md,
    on the paper's settings or any EvoGym task.

    Example: tvox grid --settings W5,Climber-v0:5,Carrier-v0:5 --seeds 1-10

    Rerunning the same command skips finished stages and resumes the rest from checkpoints.
    SIGTERM, SIGUSR1 or Ctrl-C checkpoint every running group after its current generation and exit.
    """
    from ..analysis.grid_outputs import grid_figures_and_report
    from ..evo.grid import GridPlan, run_grid

    try:
        plan = GridPlan(settings=tuple(s for s in settings.split(",") if s.strip()),
                        controllers=tuple(c.strip() for c in controllers.split(",") if c.strip()),
                        algorithms=tuple(a.strip() for a in algorithms.split(",") if a.strip()),
                        seeds=seeds, generations=generations, retrain_generations=retrain_generations,
                        population=population, steps=steps, arch=arch, precision=precision,
                        checkpoint_every=checkpoint_every)
    except ValueError as exc:
        fail(exc)
    worker_setup = (env_module_worker_setup(cfg.env for cfg in plan.coopt_configs())
                    if ray_address is not None else None)
    bar = ProgressLine("grid", "tasks")

    def progress(state):
        counts = state.counts()
        bar.update(sum(d for d, _ in counts.values()), " ".join(f"{k} {d}/{n}" for k, (d, n) in counts.items()),
                   total=sum(n for _, n in counts.values()))

    try:
        with graceful_interrupt() as stop:
            state = run_grid(plan, out, ray_address=ray_address, max_parallel=max_parallel,
                             report=grid_figures_and_report, progress=progress, use_gpu=gpu_per_task,
                             should_stop=stop, worker_setup=worker_setup)
    except (ValueError, OSError) as exc:
        bar.close()
        fail(exc)
    bar.close()
    if state.stopped:
        click.echo("grid stopped; every running group checkpointed. Rerun the same command to resume.", err=True)
        raise click.exceptions.Exit(stop.exit_code or 1)
    for stage, (done, total) in state.counts().items():
        click.echo(f"{stage}: {done}/{total} done")
    click.echo(f"report: {Path(out) / 'report.md'}")
    click.echo(f"browser page: {Path(out) / 'view.html'} (tvox view {out} --serve to watch it live)")
