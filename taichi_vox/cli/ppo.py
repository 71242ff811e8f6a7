"""`tvox ppo`: PPO controllers for one body or many bodies trained in one batch."""
from __future__ import annotations

import click

from ..learn.config import PRESETS, preset_summary
from .options import fail, out_option
from .progress import ProgressLine, graceful_interrupt


def _ppo_settings(preset, timesteps, envs_per_body, precision):
    from ..learn.config import preset as get_preset

    changes = {k: v for k, v in (("total_timesteps", timesteps), ("envs_per_body", envs_per_body),
                                 ("precision", precision)) if v is not None}
    return get_preset(preset).replace(**changes)


@click.command()
@click.option("--env", "task_id", required=True, metavar="ID", help="EvoGym task id, e.g. Walker-v0.")
@click.option("--body", "body_file", type=click.Path(dir_okay=False), default=None,
              help="One body: a JSON matrix, a .npy matrix or EvoGym's saved .npz (structure, connections).")
@click.option("--bodies", "bodies_file", type=click.Path(), default=None,
              help="Many bodies trained together: a JSON list, an (N, h, w) .npy or a directory of body files.")
@click.option("--timesteps", type=int, default=None,
              help="Timesteps per body (default: the preset's, 400000 for tvox, 1e6 for evogym).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the weights, noise and minibatches.")
@click.option("--preset", type=click.Choice(PRESETS), default="tvox", show_default=True,
              help=f"tvox: batched defaults ({preset_summary('tvox')}); evogym: EvoGym's examples "
                   f"({preset_summary('evogym')}).")
@click.option("--envs-per-body", type=click.IntRange(1), default=None, help="Environments per body (preset's default).")
@click.option("--precision", type=click.Choice(["f32", "f64"]), default=None,
              help="Physics precision (default f64, as EvoGym).")
@click.option("--device", type=click.Choice(["auto", "cpu", "cuda"]), default="auto", show_default=True,
              help="Networks and physics on the CPU or a CUDA GPU (auto: CUDA when torch sees one).")
@out_option(help="Output directory: summary.json, history.parquet, policy.pt (and checkpoint.pt).")
def ppo(task_id, body_file, bodies_file, timesteps, seed, preset, envs_per_body, precision, device, out):
    """Train PPO controllers; rerunning the same command on the same --out resumes exactly.

    Example: tvox ppo --env Walker-v0 --body biped.json --timesteps 400000 --out runs/ppo
    """
    if (body_file is None) == (bodies_file is None):
        fail(ValueError("give exactly one of --body FILE or --bodies FILE"))
    if out is None:
        fail(ValueError("--out is required"))
    if timesteps is not None and timesteps < 1:
        fail(ValueError(f"--timesteps must be positive, got {timesteps}"))
    from ..envs.body_files import read_bodies, read_body
    from ..learn.run import check_task_and_bodies, train_ppo

    try:
        config = _ppo_settings(preset, timesteps, envs_per_body, precision)
        bodies = [read_body(body_file)] if body_file is not None else read_bodies(bodies_file)
        check_task_and_bodies(task_id, bodies)
    except ValueError as exc:
        fail(exc)
    bars = []  # made at the first report, so that an error before training is the only output

    def update(p):
        if not bars:
            bars.append(ProgressLine("ppo", "timesteps per body", config.total_timesteps))
        bars[0].update(p.timesteps, f"return={p.mean_return:.3f}, env_steps_per_s={p.env_steps_per_s:.0f}")

    try:
        with graceful_interrupt() as stop:
            summary = train_ppo(task_id, bodies, out, config, seed=seed, device=device, progress=update,
                                should_stop=stop)
    except (ValueError, OSError) as exc:
        fail(exc)
    finally:
        for bar in bars:
            bar.close()
    if summary["stopped"]:
        click.echo(f"stopped at {summary['timesteps']} timesteps per body; checkpoint saved. "
                   "Rerun the same command to resume.", err=True)
        if stop.exit_code:
            raise click.exceptions.Exit(stop.exit_code)
        return
    for name, r in zip(summary["bodies"], summary["eval_return"]):
        click.echo(f"{name}: eval return {r:.4f}")
    click.echo(f"{summary['env_steps_per_s']:.0f} env-steps/s over {summary['num_envs']} envs; wrote {out}")
