"""Progress bars and stop signals around `run_evolution`.

Ctrl-C (SIGINT), SIGTERM (a scheduler's preemption) and SIGUSR1 (e.g. Slurm's `--signal`
warning before the time limit) all ask the run to checkpoint after the current generation;
the command then exits with status 128 + the signal's number (130, 143, 138), so a scheduler
sees the job as unfinished. A second Ctrl-C aborts at once (the last checkpoint stays).
"""
from __future__ import annotations

import logging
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
def graceful_interrupt(unit: str = "generation"):
    """Stop signals ask for a checkpoint after the current `unit` (a generation; tvox ppo: an update)."""
    flag = _StopFlag()

    def handler(signum, frame):
        if flag.requested:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return  # already stopping
        flag.requested, flag.signum = True, signum
        if signum == signal.SIGINT:
            click.echo(f"\ninterrupt: checkpointing after this {unit} (Ctrl-C again to abort)", err=True)
        else:
            click.echo(f"\n{signal.Signals(signum).name}: checkpointing after this {unit}, then exiting", err=True)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class ProgressLine:
    """Progress on stderr: a tqdm bar on a terminal; on a pipe or a log file one plain line per
    update (a bar there writes each update twice, joined by carriage returns)."""

    def __init__(self, desc: str, unit: str, total: int | None = None):
        self.desc, self.unit, self.total = desc, unit, total
        self._last = None
        self._bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, file=sys.stderr)

    def update(self, n: int, postfix: str = "", total: int | None = None) -> None:
        if total is not None:
            self.total = total
        if self._bar is not None:
            self._bar.total, self._bar.n = self.total, n
            self._bar.set_postfix_str(postfix, refresh=False)
            self._bar.refresh()
            return
        line = f"{self.desc}: {n}/{self.total if self.total is not None else '?'} {self.unit}"
        line += f", {postfix}" if postfix else ""
        if line != self._last:  # one line per update, none for a repeat
            click.echo(line, err=True)
            self._last = line

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _progress_bar(total: int, desc: str):
    bar = ProgressLine(desc, "gen", total)

    def update(p):
        bar.update(p.generation, f"best={p.best_fitness:.3f}, evals_per_s={p.evaluations_per_second:.1f}")

    return bar, update


class _EchoHandler(logging.Handler):
    """The package's log records, one plain line each on the stderr of the moment."""

    def emit(self, record):
        try:
            click.echo(self.format(record), err=True)
        except Exception:  # pragma: no cover - as logging.Handler does
            self.handleError(record)


def configure_logging(verbose: bool) -> None:
    """Print the package's warnings (and with `verbose` its notes) once each, as plain lines;
    without this, Python's last-resort handler prints warnings and the CLI may echo them again."""
    logger = logging.getLogger("taichi_vox")
    handler = next((h for h in logger.handlers if isinstance(h, _EchoHandler)), None)
    if handler is None:
        handler = _EchoHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
    logger.setLevel(logging.INFO if verbose else logging.WARNING)


def run_with_progress(config, dirs, bodies=None, desc="evolve", **run_kwargs):
    """run_evolution with a progress bar, holding the run directories' writer locks; returns
    (results, stopped). Stopped by a signal, it exits with `_StopFlag.exit_code`; a failed write
    (full disk, read-only directory) is a one-line error. `run_kwargs` go to run_evolution
    (controller 'ppo': `learn.codesign.codesign_kwargs`)."""
    from ..evo import run_evolution
    from ..evo.storage import lock_run_dirs

    bar, update = _progress_bar(config.generations, desc)
    try:
        with lock_run_dirs(dirs), graceful_interrupt() as stop:
            results = run_evolution(config, dirs, bodies=bodies, progress=update, should_stop=stop, **run_kwargs)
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
