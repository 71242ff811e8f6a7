"""`tvox evolve`, `tvox retrain`, `tvox evaluate`: AFPO runs and their champions."""
from __future__ import annotations

from pathlib import Path

import click

from ..controllers.constants import EVOLVE_CONTROLLERS, PPO_CONTROLLER
from ..learn.config import PRESETS as PPO_PRESETS, preset_summary  # (learn.config imports no torch)
from .options import (EVOLVE_CONTROLLER_HELP, algorithm_option, arch_option, checkpoint_every_option, controller_option, env_module_option, env_option, fail,
                      from_champions_option, generations_option, learnable_controller_option, out_option,
                      population_option, precision_option, seeds_option, steps_option)
from .progress import echo_results, run_with_progress


@click.command()
@env_module_option()
@env_option(required=True)
@click.option("--size", type=click.IntRange(3, 10), required=True, help="Body bounding box is SIZE x SIZE voxels.")
@controller_option(required=True, type=click.Choice(EVOLVE_CONTROLLERS), help=EVOLVE_CONTROLLER_HELP)
@seeds_option()
@generations_option(default=10000)
@population_option()
@out_option("runs", "Output root; runs go to OUT/{env}{size}-{controller}/seed{k} for walker and bridge "
                    "(Walker-v0 and BridgeWalker-v0 included: OUT/walker5-fixed), "
                    "OUT/{task id}-{size}-{controller}/seed{k} for a task (e.g. Climber-v0-5-fixed, and "
                    "Walker-v0-5-ppo for --controller ppo, scored by the return); "
                    "an algorithm other than afpo is appended (OUT/walker5-fixed-map-elites/seed{k}).")
@arch_option()
@precision_option()
@checkpoint_every_option()
@steps_option()
@algorithm_option()
@click.option("--ppo-timesteps", type=int, default=None,
              help="--controller ppo: PPO timesteps per new body (default: the preset's, 400000 for tvox).")
@click.option("--ppo-preset", type=click.Choice(PPO_PRESETS), default=None,
              help=f"--controller ppo: tvox (batched defaults: {preset_summary('tvox')}) or evogym (EvoGym's "
                   f"examples: {preset_summary('evogym')})  [default: tvox]")
def evolve(env, size, controller, seeds, generations, population, out, arch, precision, checkpoint_every, steps,
           algorithm, ppo_timesteps, ppo_preset):
    """Co-optimise bodies and controllers with AFPO (or --algorithm); rerunning the same command resumes.

    --controller ppo trains every generation's new bodies together with PPO (taichi_vox.learn.codesign;
    an EvoGym task id as --env; ga, afpo or map-elites).
    Ctrl-C, SIGTERM or SIGUSR1 checkpoint after the current generation and exit (status 128 + the signal).

    Example: tvox evolve --env walker --size 5 --controller fixed --seeds 1-10 --generations 10000

    Example: tvox evolve --env Climber-v0 --size 5 --controller modular --algorithm map-elites
    """
    if controller != PPO_CONTROLLER and (ppo_timesteps is not None or ppo_preset is not None):
        fail(ValueError(f"--ppo-timesteps and --ppo-preset apply only to --controller ppo, not {controller!r}"))
    if ppo_timesteps is not None and ppo_timesteps < 1:
        fail(ValueError(f"--ppo-timesteps must be positive, got {ppo_timesteps}"))
    from ..evo import EvolutionConfig, default_run_dirs

    try:
        ppo = {} if controller != PPO_CONTROLLER else {"ppo_timesteps": ppo_timesteps, "ppo_preset": ppo_preset or "tvox"}
        config = EvolutionConfig(env=env, size=size, controller=controller, generations=generations,
                                 seeds=seeds, population=population, checkpoint_every=checkpoint_every,
                                 arch=arch, precision=precision, steps=steps, algorithm=algorithm, **ppo)
        run_kwargs = {}
        if controller == PPO_CONTROLLER:
            from ..learn.codesign import codesign_kwargs

            run_kwargs = codesign_kwargs(config)
        results, _ = run_with_progress(config, default_run_dirs(out, config), desc=config.experiment, **run_kwargs)
    except ValueError as exc:
        fail(exc)
    echo_results(results)


@click.command()
@env_module_option()
@from_champions_option(help="An `evolve` output directory (repeatable); every co-optimisation run below it.")
@generations_option(default=5000)
@learnable_controller_option()
@out_option(None, "Output root (default: FIRST_SOURCE/retrain); runs go to OUT/{experiment}-retrain-{controller}/seed{k}.")
@population_option()
@arch_option()
@precision_option()
@checkpoint_every_option()
@steps_option()
@env_option(default=None, help="Retrain the bodies in this world instead of their own (transfer across tasks; "
                               "default: each run's env). Runs then go to OUT/{experiment}-retrain-{controller}-on-{ENV}.")
def retrain(sources, generations, controller, out, population, arch, precision, checkpoint_every, steps, env):
    """Freeze each run's champion body and evolve fresh controllers on it (the transfer study).

    With --env, in another task: a world that cannot hold the bodies is refused before anything is written.

    Example: tvox retrain --from-champions runs/walker5-fixed --generations 5000

    Example: tvox retrain --from-champions runs/walker5-fixed --env Carrier-v0
    """
    from ..evo.champions import load_champions, retrain_plans

    out = Path(out) if out else Path(sources[0]) / "retrain"
    try:
        records = load_champions(sources)
        plans = retrain_plans(records, out, generations, controller=controller, env=env, population=population,
                              arch=arch, precision=precision, checkpoint_every=checkpoint_every, steps=steps)
        for cfg, dirs, bodies in plans:
            desc = f"{cfg.source} -> {controller}" + (f" on {cfg.env}" if cfg.source_env else "")
            results, stopped = run_with_progress(cfg, dirs, bodies=bodies, desc=desc)
            echo_results(results)
            if stopped:
                return
    except ValueError as exc:
        fail(exc)


@click.command("evaluate")
@env_module_option()
@from_champions_option()
@controller_option(default="fixed", show_default=True,
                   help="Controller to score the champion bodies with (learnable ones reuse the champion's weights).")
@out_option(None, "CSV table to write (default: FIRST_SOURCE/evaluate-{controller}.csv, "
                  "FIRST_SOURCE/evaluate-{controller}-on-{ENV}.csv with --env).", file=True)
@arch_option()
@steps_option()
@env_option(default=None, help="Score the bodies in this world instead of their own (transfer across tasks; "
                               "default: each run's env).")
def evaluate_cmd(sources, controller, out, arch, steps, env):
    """Score every champion's body under another controller and write a table.

    With --env, in another task: a world that cannot hold the bodies is refused before anything is written.

    Example: tvox evaluate --from-champions runs/walker5-modular --controller fixed

    Example: tvox evaluate --from-champions runs/walker5-fixed --env Carrier-v0
    """
    from ..evo.champions import cross_evaluate, load_champions
    from ..evo.settings import canonical_env
    from ..evo.storage import evaluate_table_path, lock_table, write_table

    env = canonical_env(env, controller) if env else None  # Walker-v0 is walker: not another task
    out = Path(out) if out else evaluate_table_path(sources[0], controller, env)
    try:
        with lock_table(out):
            table = cross_evaluate(load_champions(sources), controller=controller, arch=arch, steps=steps, env=env)
            write_table(out, table)
    except (ValueError, OSError) as exc:
        fail(exc)
    summary = table.groupby(["setting", "run_controller"])["fitness"].mean()
    for (setting, run_ctrl), mean in summary.items():
        where = f" on {env}" if env else ""
        click.echo(f"{setting} {run_ctrl} champions under {controller}{where}: mean fitness {mean:.4f}")
    click.echo(f"wrote {out}")
