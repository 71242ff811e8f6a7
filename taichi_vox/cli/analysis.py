"""`tvox figures` and `tvox render`: drawing from run directories."""
from __future__ import annotations

from pathlib import Path

import click

from .options import arch_option, env_module_option, fail, out_option, steps_option


@click.command()
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False))
@out_option(None, "Directory for PNG/PDF and summary.csv [default: FIRST_RESULTS/figures].")
def figures(results, out):
    """Draw the paper's figures from any set of run directories (PNG + PDF + summary.csv).

    Each figure the runs cannot give is named with the reason ("skipped tsne: ...").

    Example: tvox figures runs
    """
    from ..analysis import make_all_figures

    out = out or str(Path(results[0]) / "figures")
    try:
        written = make_all_figures(list(results), out)
    except ValueError as exc:
        fail(exc)
    for name in written.get("files", []) if isinstance(written, dict) else []:
        click.echo(str(name))
    # each skipped figure's note was printed once already, as the library's warning
    click.echo(f"figures in {out}")


@click.command()
@env_module_option()
@click.argument("rundir", type=click.Path(exists=True, file_okay=False))
@click.option("--frames", type=click.IntRange(2), default=15, show_default=True, help="Snapshots in the timelapse strip.")
@click.option("--gif/--no-gif", default=False, show_default=True, help="Also write an animated GIF of the episode.")
@out_option(None, "Output directory (default: RUNDIR).")
@arch_option()
@steps_option()
def render(rundir, frames, gif, out, arch, steps):
    """Timelapse strip (and optionally a GIF) of a run champion's episode, drawn headless.

    RUNDIR: a run directory of tvox evolve, retrain or grid (any controller, PPO included) or a
    tvox ppo directory (one strip per body).

    Example: tvox render runs/walker5-fixed/seed1 --gif
    """
    from ..analysis.render import render_champion
    from ..evo.storage import RunDirError

    try:
        written = render_champion(rundir, Path(out) if out else Path(rundir), n_frames=frames, gif=gif,
                                  steps=steps, arch=arch)
    except RunDirError as exc:
        fail(f"cannot read the champion of {rundir}: {exc}")
    except ValueError as exc:
        fail(exc)
    for path in written["files"]:
        click.echo(f"wrote {path}")
    click.echo(f"{written['score']} {written['fitness']:.4f}" + (f" (stored {written['stored_fitness']:.4f})"
                                                    if written["stored_fitness"] is not None else ""))
