"""`tvox ppo`: PPO controllers for one body or many bodies trained in one batch."""
from __future__ import annotations

import math
from pathlib import Path

import click

from ..learn.config import PRESETS, preset_summary
from .options import LazyChoice, arch_option, env_module_option, fail, out_option, ppo_world_names, single_seed_option
from .progress import ProgressLine, graceful_interrupt

EXAMPLE = "tvox ppo --env Walker-v0 --body biped.json --timesteps 400000 --out runs/ppo-biped"


def _ppo_settings(preset, timesteps, envs_per_body, precision):
    from ..learn.config import preset as get_preset

    changes = {k: v for k, v in (("total_timesteps", timesteps), ("envs_per_body", envs_per_body),
                                 ("precision", precision)) if v is not None}
    return get_preset(preset).replace(**changes)


def default_ppo_out(task_id: str, body_file, bodies_file, seed: int) -> Path:
    """runs/ppo-{task id}-{body file's stem}-seed{k}: below ./runs, as every command that starts runs."""
    stem = Path(body_file or bodies_file).stem or "bodies"
    return Path("runs") / f"ppo-{task_id}-{stem}-seed{seed}"


def trained_timesteps(config) -> int:
    """Timesteps per body a job trains: --timesteps rounded up to whole rollouts (as SB3 does)."""
    return math.ceil(config.total_timesteps / config.rollout_size) * config.rollout_size


@click.command()
@env_module_option()
@click.option("--env", "task_id", required=True, type=LazyChoice(ppo_world_names), metavar="ENV",
              help="EvoGym task id, e.g. Walker-v0 (case ignored; walker and bridge name Walker-v0 and "
                   "BridgeWalker-v0). Scored by the task's episode return.")
@click.option("--body", "body_file", type=click.Path(dir_okay=False), default=None,
              help="One body: a JSON matrix, a .npy matrix or EvoGym's saved .npz (structure, connections).")
@click.option("--bodies", "bodies_file", type=click.Path(), default=None,
              help="Many bodies trained together: a JSON list, an (N, h, w) .npy or a directory of body files.")
@click.option("--timesteps", type=click.IntRange(1), default=None,
              help="Timesteps per body, rounded up to whole rollouts (default: the preset's, 400000 for tvox, "
                   "1e6 for evogym).")
@single_seed_option(help="The seed of the weights, noise and minibatches (one seed per job).")
@click.option("--preset", type=click.Choice(PRESETS), default="tvox", show_default=True,
              help=f"tvox: batched defaults ({preset_summary('tvox')}); evogym: EvoGym's examples "
                   f"({preset_summary('evogym')}).")
@click.option("--envs-per-body", type=click.IntRange(1), default=None, help="Environments per body (preset's default).")
@click.option("--precision", type=click.Choice(["f64", "f32"]), default=None,
              help="Physics precision (default f64, as EvoGym).")
@arch_option()
@out_option(None, "Output directory: summary.json, history.parquet, policy.pt (and checkpoint.pt) "
                  "[default: runs/ppo-{ENV}-{body file name}-seed{SEED}].")
def ppo(task_id, body_file, bodies_file, timesteps, seed, preset, envs_per_body, precision, arch, out):
    """Train PPO controllers; rerunning the same command on the same --out resumes exactly.

    Example: tvox ppo --env Walker-v0 --body biped.json --timesteps 400000 --out runs/ppo-biped
    """
    if (body_file is None) == (bodies_file is None):
        fail(ValueError("give exactly one of --body FILE or --bodies FILE"))
    from ..envs.body_files import read_bodies, read_body
    from ..evo.settings import canonical_env
    from ..learn.run import check_task_and_bodies, train_ppo

    task_id = canonical_env(task_id, "ppo")  # walker -> Walker-v0
    out = Path(out) if out else default_ppo_out(task_id, body_file, bodies_file, seed)
    try:
        config = _ppo_settings(preset, timesteps, envs_per_body, precision)
        bodies = [read_body(body_file)] if body_file is not None else read_bodies(bodies_file)
        check_task_and_bodies(task_id, bodies)
    except ValueError as exc:
        fail(exc)
    total = trained_timesteps(config)
    if total != config.total_timesteps:
        click.echo(f"training {total} timesteps per body: {config.total_timesteps} rounded up to whole rollouts "
                   f"of {config.rollout_size}", err=True)
    bars = []  # made at the first report, so that an error before training is the only output
    last_return = [None]

    def update(p):
        if not bars:
            bars.append(ProgressLine("ppo", "timesteps per body", total))
        if math.isfinite(p.mean_return):
            last_return[0] = p.mean_return
        shown = ("no training episode ended yet" if last_return[0] is None
                 else f"last episode return={last_return[0]:.3f}")
        bars[0].update(p.timesteps, f"{shown}, env_steps_per_s={p.env_steps_per_s:.0f}")

    try:
        with graceful_interrupt(unit="update") as stop:
            summary = train_ppo(task_id, bodies, out, config, seed=seed, device=arch, progress=update,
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
