"""`tvox`: thin click commands over the taichi_vox library."""
from __future__ import annotations

import signal
import sys
from contextlib import contextmanager
from pathlib import Path

import click

ENV_CHOICE = click.Choice(["walker", "bridge"])
ARCH_CHOICE = click.Choice(["auto", "cpu", "cuda"])
PRECISION_CHOICE = click.Choice(["f64", "f32"])


def parse_seeds(text: str) -> tuple[int, ...]:
    """'1-10' -> 1..10; '1,4,7' -> (1, 4, 7); ranges and lists combine: '1-3,8'."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            elif part:
                seeds.append(int(part))
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a seed list such as 1-10 or 1,3,5") from None
    if not seeds:
        raise click.BadParameter("no seeds given")
    return tuple(seeds)


class _StopFlag:
    """First Ctrl-C asks the run to checkpoint and stop after the current generation."""

    def __init__(self):
        self.requested = False

    def __call__(self) -> bool:
        return self.requested


@contextmanager
def graceful_interrupt():
    flag = _StopFlag()

    def handler(signum, frame):
        if flag.requested:
            raise KeyboardInterrupt
        flag.requested = True
        click.echo("\ninterrupt: checkpointing after this generation (Ctrl-C again to abort)", err=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def _progress_bar(total: int, desc: str):
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="gen", dynamic_ncols=True, file=sys.stderr)

    def update(p):
        bar.n = p.generation
        bar.set_postfix(best=f"{p.best_fitness:.3f}", evals_per_s=f"{p.evaluations_per_second:.1f}")
        bar.refresh()

    return bar, update


def _fail(exc: Exception):
    raise click.ClickException(str(exc)) from None


def run_with_progress(config, dirs, bodies=None, desc="evolve"):
    from ..evo import run_evolution

    bar, update = _progress_bar(config.generations, desc)
    try:
        with graceful_interrupt() as stop:
            results = run_evolution(config, dirs, bodies=bodies, progress=update, should_stop=stop)
    finally:
        bar.close()
    if stop.requested:
        gen = min(r.generation for r in results)
        click.echo(f"stopped at generation {gen}; checkpoint saved. Rerun the same command to resume.", err=True)
        return results, True
    return results, False


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="taichi_vox")
def main():
    """Batched EvoGym-faithful voxel soft robots and AFPO brain-body co-optimisation."""


@main.command()
@click.option("--env", type=ENV_CHOICE, default="walker", show_default=True, help="World: flat Walker-v0 or soft BridgeWalker-v0.")
@click.option("--steps", type=click.IntRange(1), default=500, show_default=True, help="Episode length in env steps.")
@click.option("--arch", type=ARCH_CHOICE, default="auto", show_default=True, help="Taichi backend (auto: CUDA when available).")
def simulate(env, steps, arch):
    """Score a few example bodies with the fixed controller (a quick installation check)."""
    import numpy as np

    import taichi_vox as tv

    bodies = [
        np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
        np.array([[1, 3, 2], [4, 0, 3], [3, 1, 4]]),
        np.array([[0, 4, 4, 0], [3, 3, 3, 3], [4, 0, 0, 4]]),
    ]
    try:
        res = tv.evaluate(bodies, env=env, steps=steps, arch=arch)
    except ValueError as exc:
        _fail(exc)
    for i, body in enumerate(bodies):
        click.echo(f"body {i} ({body.shape[0]}x{body.shape[1]}): fitness {res.fitness[i]:.4f}, "
                   f"dx {res.dx[i]:+.4f}, steps {res.steps[i]}, goal {bool(res.reached_goal[i])}, "
                   f"unstable {bool(res.unstable[i])}")


@main.command()
@click.option("--env", type=ENV_CHOICE, required=True, help="World: walker (Walker-v0) or bridge (BridgeWalker-v0).")
@click.option("--size", type=click.IntRange(3, 10), required=True, help="Body bounding box is SIZE x SIZE voxels.")
@click.option("--controller", type=click.Choice(["fixed", "modular", "global"]), required=True,
              help="fixed: open-loop 0.6/1.6 alternation; modular: shared per-voxel MLP; global: one MLP.")
@click.option("--seeds", default="1-10", show_default=True, help="Seeds run in lockstep, e.g. 1-10 or 1,3,5.")
@click.option("--generations", type=click.IntRange(1), default=10000, show_default=True, help="AFPO generations.")
@click.option("--population", type=click.IntRange(1), default=16, show_default=True, help="Parents kept each generation.")
@click.option("--out", type=click.Path(file_okay=False), default="runs", show_default=True,
              help="Output root; runs go to OUT/{env}{size}-{controller}/seed{k}.")
@click.option("--arch", type=ARCH_CHOICE, default="auto", show_default=True, help="Taichi backend.")
@click.option("--precision", type=PRECISION_CHOICE, default="f64", show_default=True, help="Float precision of the physics.")
@click.option("--checkpoint-every", type=click.IntRange(1), default=50, show_default=True, help="Checkpoint interval in generations.")
@click.option("--steps", type=click.IntRange(1), default=500, show_default=True, help="Episode length in env steps.")
def evolve(env, size, controller, seeds, generations, population, out, arch, precision, checkpoint_every, steps):
    """Co-optimise bodies and controllers with AFPO; rerunning the same command resumes.

    Ctrl-C checkpoints after the current generation and exits cleanly.
    """
    from ..evo import EvolutionConfig, default_run_dirs

    try:
        config = EvolutionConfig(env=env, size=size, controller=controller, generations=generations,
                                 seeds=parse_seeds(seeds), population=population, checkpoint_every=checkpoint_every,
                                 arch=arch, precision=precision, steps=steps)
        dirs = default_run_dirs(out, config)
        results, _ = run_with_progress(config, dirs, desc=config.setting)
    except ValueError as exc:
        _fail(exc)
    for r in results:
        click.echo(f"{r.run_dir}: generation {r.generation}, champion fitness {r.champion.fitness:.4f}")


@main.command()
@click.option("--from-champions", "sources", type=click.Path(exists=True, file_okay=False), multiple=True,
              required=True, help="An `evolve` output directory (repeatable); every co-optimisation run below it.")
@click.option("--generations", type=click.IntRange(1), default=5000, show_default=True, help="AFPO generations.")
@click.option("--controller", type=click.Choice(["modular", "global"]), default="modular", show_default=True,
              help="The fresh learnable controller evolved on the frozen bodies.")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Output root (default: FIRST_SOURCE/retrain); runs go to OUT/{setting}-retrain-{controller}/seed{k}.")
@click.option("--population", type=click.IntRange(1), default=16, show_default=True, help="Parents kept each generation.")
@click.option("--arch", type=ARCH_CHOICE, default="auto", show_default=True, help="Taichi backend.")
@click.option("--precision", type=PRECISION_CHOICE, default="f64", show_default=True, help="Float precision.")
@click.option("--checkpoint-every", type=click.IntRange(1), default=50, show_default=True, help="Checkpoint interval.")
@click.option("--steps", type=click.IntRange(1), default=500, show_default=True, help="Episode length in env steps.")
def retrain(sources, generations, controller, out, population, arch, precision, checkpoint_every, steps):
    """Freeze each run's champion body and evolve fresh controllers on it (the transfer study)."""
    from ..evo.champions import load_champions, retrain_plans

    out = Path(out) if out else Path(sources[0]) / "retrain"
    try:
        records = load_champions(sources)
        plans = retrain_plans(records, out, generations, controller=controller, population=population,
                              arch=arch, precision=precision, checkpoint_every=checkpoint_every, steps=steps)
        for cfg, dirs, bodies in plans:
            results, stopped = run_with_progress(cfg, dirs, bodies=bodies, desc=f"{cfg.source} -> {controller}")
            for r in results:
                click.echo(f"{r.run_dir}: generation {r.generation}, champion fitness {r.champion.fitness:.4f}")
            if stopped:
                return
    except ValueError as exc:
        _fail(exc)


@main.command("evaluate")
@click.option("--from-champions", "sources", type=click.Path(exists=True, file_okay=False), multiple=True,
              required=True, help="An `evolve` output directory (repeatable).")
@click.option("--controller", type=click.Choice(["fixed", "modular", "global"]), default="fixed", show_default=True,
              help="Controller to score the champion bodies with (learnable ones reuse the champion's weights).")
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="CSV table to write (default: FIRST_SOURCE/evaluate-{controller}.csv).")
@click.option("--arch", type=ARCH_CHOICE, default="auto", show_default=True, help="Taichi backend.")
@click.option("--steps", type=click.IntRange(1), default=500, show_default=True, help="Episode length in env steps.")
def evaluate_cmd(sources, controller, out, arch, steps):
    """Score every champion's body under another controller and write a table."""
    from ..evo.champions import cross_evaluate, load_champions

    out = Path(out) if out else Path(sources[0]) / f"evaluate-{controller}.csv"
    try:
        table = cross_evaluate(load_champions(sources), controller=controller, arch=arch, steps=steps)
    except ValueError as exc:
        _fail(exc)
    out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False)
    summary = table.groupby(["setting", "run_controller"])["fitness"].mean()
    for (setting, run_ctrl), mean in summary.items():
        click.echo(f"{setting} {run_ctrl} champions under {controller}: mean fitness {mean:.4f}")
    click.echo(f"wrote {out}")


@main.command()
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(file_okay=False), default="figures", show_default=True, help="Directory for PNG/PDF and summary.csv.")
def figures(results, out):
    """Draw the paper's figures from any set of run directories (PNG + PDF + summary.csv)."""
    from ..analysis import make_all_figures

    try:
        written = make_all_figures(list(results), out)
    except ValueError as exc:
        _fail(exc)
    for name in written.get("files", []) if isinstance(written, dict) else []:
        click.echo(str(name))
    click.echo(f"figures in {out}")


@main.command()
@click.argument("rundir", type=click.Path(exists=True, file_okay=False))
@click.option("--frames", type=click.IntRange(2), default=15, show_default=True, help="Snapshots in the timelapse strip.")
@click.option("--gif/--no-gif", default=False, show_default=True, help="Also write an animated GIF of the episode.")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="Output directory (default: RUNDIR).")
@click.option("--arch", type=ARCH_CHOICE, default="auto", show_default=True, help="Taichi backend.")
@click.option("--steps", type=click.IntRange(1), default=500, show_default=True, help="Episode length in env steps.")
def render(rundir, frames, gif, out, arch, steps):
    """Timelapse strip (and optionally a GIF) of a run champion's episode, drawn headless."""
    from ..analysis import render as rd
    from ..envs import build_voxel_object, get_world
    from ..evaluation import record_trajectory
    from ..evo.champions import load_champion

    try:
        champ = load_champion(rundir)
    except ValueError as exc:
        _fail(exc)
    out = Path(out) if out else Path(rundir)
    out.mkdir(parents=True, exist_ok=True)
    weights = None if champ.controller == "fixed" else champ.weights()
    robot_frames, terrain_frames, res = record_trajectory(champ.body, champ.env, champ.controller, weights,
                                                          steps=steps, arch=arch)
    world = get_world(champ.env)
    robot = build_voxel_object(champ.body, world.robot_origin)
    seq = list(zip(robot_frames, terrain_frames))
    png = out / "timelapse.png"
    rd.timelapse(seq, robot, world.terrain, png, n_frames=frames)
    click.echo(f"wrote {png} (fitness {res.fitness[0]:.4f})")
    if gif:
        path = out / "episode.gif"
        rd.animate_gif(seq, robot, world.terrain, path)
        click.echo(f"wrote {path}")


def _grid_report(out: Path) -> None:
    from ..analysis import make_all_figures
    from ..analysis.report import write_report

    make_all_figures([out / "coopt", out / "retrain"] if (out / "retrain").exists() else [out / "coopt"],
                     out / "figures")
    write_report(out, out / "figures")


@main.command()
@click.option("--settings", default="W5,W7,B5,B7", show_default=True, help="Comma-separated settings (W=walker, B=bridge, then size).")
@click.option("--controllers", default="fixed,modular", show_default=True, help="Comma-separated co-optimised controllers.")
@click.option("--seeds", default="1-10", show_default=True, help="Seeds per setting x controller, e.g. 1-10.")
@click.option("--generations", type=click.IntRange(1), default=10000, show_default=True, help="Co-optimisation generations.")
@click.option("--retrain-generations", type=click.IntRange(1), default=5000, show_default=True, help="Retraining generations.")
@click.option("--out", type=click.Path(file_okay=False), default="grid", show_default=True, help="Grid directory (grid.json, stages, report.md).")
@click.option("--ray-address", default=None, help="Run each setting x controller group as a Ray task on this cluster ('auto', an address, or 'local' for a local Ray).")
@click.option("--max-parallel", type=click.IntRange(1), default=None, help="At most this many groups at once on Ray.")
@click.option("--population", type=click.IntRange(1), default=16, show_default=True, help="AFPO population.")
@click.option("--steps", type=click.IntRange(1), default=500, show_default=True, help="Episode length in env steps.")
@click.option("--arch", type=ARCH_CHOICE, default="auto", show_default=True, help="Taichi backend.")
@click.option("--precision", type=PRECISION_CHOICE, default="f64", show_default=True, help="Float precision.")
@click.option("--checkpoint-every", type=click.IntRange(1), default=50, show_default=True, help="Checkpoint interval.")
@click.option("--gpu-per-task/--no-gpu-per-task", default=False, show_default=True, help="On Ray, give each group one GPU instead of one CPU.")
def grid(settings, controllers, seeds, generations, retrain_generations, out, ray_address, max_parallel,
         population, steps, arch, precision, checkpoint_every, gpu_per_task):
    """The whole paper: co-optimisation, retraining, fixed-on-modular, figures and report.md.

    Rerunning the same command skips finished stages and resumes the rest from checkpoints.
    """
    from tqdm import tqdm

    from ..evo.grid import GridPlan, run_grid

    try:
        plan = GridPlan(settings=tuple(s for s in settings.split(",") if s.strip()),
                        controllers=tuple(c.strip() for c in controllers.split(",") if c.strip()),
                        seeds=parse_seeds(seeds), generations=generations, retrain_generations=retrain_generations,
                        population=population, steps=steps, arch=arch, precision=precision,
                        checkpoint_every=checkpoint_every)
    except ValueError as exc:
        _fail(exc)
    bar = tqdm(desc="grid", unit="task", file=sys.stderr, dynamic_ncols=True)

    def progress(state):
        counts = state.counts()
        bar.total = sum(n for _, n in counts.values())
        bar.n = sum(d for d, _ in counts.values())
        bar.set_postfix_str(" ".join(f"{k} {d}/{n}" for k, (d, n) in counts.items()))
        bar.refresh()

    try:
        state = run_grid(plan, out, ray_address=ray_address, max_parallel=max_parallel, report=_grid_report,
                         progress=progress, use_gpu=gpu_per_task)
    except ValueError as exc:
        bar.close()
        _fail(exc)
    bar.close()
    for stage, (done, total) in state.counts().items():
        click.echo(f"{stage}: {done}/{total} done")
    click.echo(f"report: {Path(out) / 'report.md'}")
