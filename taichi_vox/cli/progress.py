"""Progress bars and Ctrl-C handling around `run_evolution`."""
from __future__ import annotations

import signal
import sys
from contextlib import contextmanager

import click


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


def run_with_progress(config, dirs, bodies=None, desc="evolve"):
    """run_evolution with a progress bar; returns (results, stopped by Ctrl-C)."""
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


def echo_results(results) -> None:
    for r in results:
        click.echo(f"{r.run_dir}: generation {r.generation}, champion fitness {r.champion.fitness:.4f}")
