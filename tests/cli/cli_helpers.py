"""What the CLI tests share: `tvox` invoked in-process, and a Ctrl-C that arrives as soon as the
first generation is done."""
from click.testing import CliRunner

from taichi_vox import cli


def invoke(args):
    return CliRunner().invoke(cli.main, args, catch_exceptions=False)


def stop_after_first_generation(monkeypatch) -> None:
    """Every stop-flag check reports a request (`monkeypatch.undo()` restores the real flag)."""
    class StopAfterFirst(cli.progress._StopFlag):
        def __call__(self):
            self.requested = True
            return True

    monkeypatch.setattr(cli.progress, "_StopFlag", StopAfterFirst)
