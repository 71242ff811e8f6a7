"""Progress bars and stop signals around `run_evolution`.

Ctrl-C (SIGINT), SIGTERM (a scheduler's preemption) and SIGUSR1 (e.g. Slurm's `--signal`
warning before the time limit) all ask the run to checkpoint after the current generation;
the command then exits with status 128 + the signal's number (130, 143, 138), so a scheduler
sees the job as unfinished. A second Ctrl-C aborts at once (the last checkpoint stays).
"""
from __future__ import annotations

import signal
import sys
from contextlib import contextmanager

import click

from .options import fail


STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGUSR1") if hasattr(signal, n))


class _StopFlag:
    """The first stop signal asks the run to checkpoint and stop after the current generation."""

    def __init__(self):
        self.requested = False
        self.signum: int | None = None  # the signal that asked (None: asked in code)

    def __call__(self) -> bool:
        return self.requested

    @property
    def exit_code(self) -> int:
        """128 + the signal's number (the shell's convention), 0 when no signal asked."""
        return 0 if self.signum is None else 128 + int(self.signum)


@contextmanager
def graceful_interrupt():
    flag = _StopFlag()

    def handler(signum, frame):
        if flag.requested:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return  # already stopping
        flag.requested, flag.signum = True, signum
        if signum == signal.SIGINT:
            click.echo("\ninterrupt: checkpointing after this generation (Ctrl-C again to abort)", err=True)
        else:
            click.echo(f"\n{signal.Signals(signum).name}: checkpointing after this generation, then exiting", err=True)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _progress_bar(total: int, desc: str):
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="gen", dynamic_ncols=True, file=sys.stderr)

    def update(p):
        bar.n = p.generation
        bar.set_postfix(best=f"{p.best_fitness:.3f}", evals_per_s=f"{p.evaluations_per_second:.1f}")
        bar.refresh()

    return bar, update


def run_with_progress(config, dirs, bodies=None, desc="evolve"):
    """run_evolution with a progress bar, holding the run directories' writer locks; returns
    (results, stopped). Stopped by a signal, it exits with `_StopFlag.exit_code`; a failed write
    (full disk, read-only directory) is a one-line error."""
    from ..evo import run_evolution
    from ..evo.storage import lock_run_dirs

    bar, update = _progress_bar(config.generations, desc)
    try:
        with lock_run_dirs(dirs), graceful_interrupt() as stop:
            results = run_evolution(config, dirs, bodies=bodies, progress=update, should_stop=stop)
    except OSError as exc:
        fail(exc)
    finally:
        bar.close()
    if stop.requested:
        gen = min(r.generation for r in results)
        click.echo(f"stopped at generation {gen}; checkpoint saved. Rerun the same command to resume.", err=True)
        if stop.exit_code:
            raise click.exceptions.Exit(stop.exit_code)
        return results, True
    return results, False


def echo_results(results) -> None:
    for r in results:
        click.echo(f"{r.run_dir}: generation {r.generation}, champion fitness {r.champion.fitness:.4f}")
