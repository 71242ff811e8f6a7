"""`tvox view`: one self-contained HTML page of runs, curves and champion replays."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from .options import arch_option, env_module_option, fail


@click.command()
@env_module_option(help="A Python file or module that defines tasks with taichi_vox.register_task: the runs of "
                        "them get replays (repeatable; their config.json names it as env_module).")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="The HTML file to write [default: PATH/view.html for the first PATH].")
@click.option("--serve", is_flag=True, help="Serve the page on localhost instead of writing it; it reloads "
                                            "itself whenever a run below PATH writes (e.g. while a grid runs).")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to serve on (with --serve).")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="Port to serve on (with --serve; 0 picks a free one).")
@click.option("--interval", type=click.FloatRange(0.2), default=5.0, show_default=True,
              help="Seconds between checks for changed runs (with --serve).")
@click.option("--every", type=click.IntRange(1), default=4, show_default=True,
              help="Env steps between recorded replay frames.")
@click.option("--replays/--no-replays", default=True, show_default=True,
              help="Re-simulate every champion for the replay players.")
@arch_option(default=None, show_default=False,
             help="Backend of the replays [default: each run's own, from config.json].")
def view(paths, out, serve, host, port, interval, every, replays, arch):
    """Write one offline HTML page for a run directory, an experiment or a whole grid: the runs
    table, fitness and diversity curves, champion replays, body tiles, and the transfer matrix
    and the paper's claims when present.

    Example: tvox view runs

    Example: tvox view runs/walker5-fixed/seed1 --no-replays --out page.html
    """
    from tqdm import tqdm

    from ..analysis.view import ViewError, ViewServer, write_view

    kwargs = {"replays": replays, "every": every, "arch": arch}
    if serve:
        click.echo(f"building the page of {', '.join(paths)}" + (" (re-simulating the champions)" if replays else ""))
        try:
            server = ViewServer(list(paths), host=host, port=port, interval=interval, **kwargs)
        except OSError as exc:
            fail(f"cannot serve on {host}:{port}: {exc}")
        click.echo(f"serving {server.url} (Ctrl-C stops)")
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            click.echo("stopped")
        return
    target = Path(out) if out else Path(paths[0]) / "view.html"
    bar = tqdm(desc="replays", unit="run", file=sys.stderr, dynamic_ncols=True, disable=not replays, delay=1.0)
    try:
        written = write_view(list(paths), target, progress=bar.update, **kwargs)
    except ViewError as exc:
        bar.close()
        fail(exc)
    bar.close()
    click.echo(f"wrote {written} ({written.stat().st_size / 1e6:.2f} MB)")
