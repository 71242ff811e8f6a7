"""`tvox`: thin click commands over the taichi_vox library, one module per command group.

`options` declares the shared options once; `progress` wraps run_evolution with a progress bar
and Ctrl-C handling. Commands import the library inside their bodies, so `tvox --help` and
argument errors never load Taichi or torch. Taichi's start-up banner shows only with
--taichi-banner (or TVOX_TAICHI_BANNER=1); --verbose shows the package's notes besides its warnings.
"""
from __future__ import annotations

import os

import click

from .analysis import figures, render
from .evolve import evaluate_cmd, evolve, retrain
from .grid import grid
from .ppo import ppo
from .landscape import landscape
from .simulate import simulate
from .view import view


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="taichi_vox")
@click.option("--verbose", "-v", is_flag=True, help="Also print the package's notes (e.g. figures not drawn).")
@click.option("--taichi-banner", is_flag=True, help="Show Taichi's start-up banner ([Taichi] version, Starting on arch).")
def main(verbose, taichi_banner):
    """Batched EvoGym-faithful voxel soft robots and AFPO brain-body co-optimisation.

    \b
    Options mean the same in every command: --env (a world; walker and
    Walker-v0 are one world, scored by the paper's R, every other task
    by its episode return, a PPO controller by its return), --env-module (a
    Python file that defines tasks of your own with register_task, whose ids
    --env then takes), --seeds (a list such as 1-10; one seed where
    a command runs one), --arch (the backend), --out (where results go).
    --out by default: a command that starts runs writes below ./runs
    (evolve: runs/, grid: runs/grid, landscape: runs/landscape, ppo:
    runs/ppo-ENV-BODY-seedK); a command that reads runs writes beside
    the first one it reads (retrain: SOURCE/retrain, evaluate:
    SOURCE/evaluate-*.csv, figures: PATH/figures, view: PATH/view.html,
    render: RUNDIR).
    Exit status: 0 done; 1 the command failed (a refused input, a run
    that cannot be read or written); 2 a usage error (an unknown
    option, command or name, a missing or malformed value); 128 + the
    signal after a stop signal (a checkpoint is kept).
    """
    from .progress import configure_logging

    if taichi_banner:
        os.environ["TVOX_TAICHI_BANNER"] = "1"
        os.environ["ENABLE_TAICHI_HEADER_PRINT"] = "True"
    configure_logging(verbose)


for _command in (simulate, evolve, retrain, evaluate_cmd, figures, render, grid, view, landscape, ppo):
    main.add_command(_command)

__all__ = ["main"]
