"""SIGTERM (a scheduler's preemption) and SIGUSR1 (a scheduler's warning) stop `tvox evolve` and
`tvox grid` after the current generation: checkpoint saved, one line saying so, exit status
128 + the signal, no lock left behind; the stopped evolve resumes to the uninterrupted result."""
import json
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from taichi_vox.cli.progress import _StopFlag, graceful_interrupt
from taichi_vox.evo import RunDir

from cli_helpers import invoke

pytestmark = pytest.mark.slow

TVOX = [sys.executable, "-c", "from taichi_vox.cli import main; main()"]
TINY = ["--arch", "cpu", "--steps", "20", "--checkpoint-every", "100000"]


def start(args, wait_for, timeout=120):
    """Start tvox and return once `wait_for` exists (the run is inside its generation loop)."""
    proc = subprocess.Popen(TVOX + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not wait_for.exists():
        if proc.poll() is not None:
            raise AssertionError(f"tvox ended early ({proc.returncode}): {proc.stderr.read()}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            raise AssertionError("tvox did not start its run in time")
        time.sleep(0.05)
    time.sleep(0.5)  # a few generations in
    return proc


def stop(proc, signum):
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def evolve_args(out, generations):
    return ["evolve", "--env", "walker", "--size", "3", "--controller", "fixed", "--seeds", "1-2",
            "--generations", str(generations), "--out", str(out), *TINY]


def no_locks_left(root):
    return not list(root.rglob(RunDir.LOCK)) and not list(root.rglob("*.lock"))


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGUSR1])
def test_evolve_stops_checkpointed_and_resumes_exactly(tmp_path, signum):
    out = tmp_path / "runs"
    run1 = out / "walker3-fixed" / "seed1"
    proc = start(evolve_args(out, 100000), run1 / "config.json")
    code, _, err = stop(proc, signum)
    name = signal.Signals(signum).name
    assert code == 128 + signum, err
    assert f"{name}: checkpointing after this generation, then exiting" in err
    assert "Traceback" not in err
    lines = [l for l in err.splitlines() if "stopped at generation" in l]
    assert len(lines) == 1 and "Rerun the same command to resume" in lines[0]
    gen = int(lines[0].split("stopped at generation ")[1].split(";")[0])
    for seed in (1, 2):
        d = RunDir(out / "walker3-fixed" / f"seed{seed}")
        assert d.load_checkpoint().generation == gen
        assert len(d.read_history()) == gen + 1
    assert no_locks_left(out)
    if signum != signal.SIGTERM:
        return
    # the stopped run resumes to exactly what an uninterrupted run of the same length gives
    target = gen + 2
    assert invoke(evolve_args(out, target)).exit_code == 0
    straight = tmp_path / "straight"
    assert invoke(evolve_args(straight, target)).exit_code == 0
    for seed in (1, 2):
        a = pd.read_parquet(straight / "walker3-fixed" / f"seed{seed}" / "history.parquet")
        b = pd.read_parquet(out / "walker3-fixed" / f"seed{seed}" / "history.parquet")
        pd.testing.assert_frame_equal(a.drop(columns="wall_time"), b.drop(columns="wall_time"))
        ca = json.loads((straight / "walker3-fixed" / f"seed{seed}" / "champion.json").read_text())
        cb = json.loads((out / "walker3-fixed" / f"seed{seed}" / "champion.json").read_text())
        assert ca == cb


def test_grid_stops_checkpointed_on_sigusr1_then_sigterm(tmp_path):
    """SIGUSR1 stops the grid; a SIGTERM that follows while it checkpoints changes nothing."""
    out = tmp_path / "grid"
    run1 = out / "coopt" / "walker3-fixed" / "seed1"
    proc = start(["grid", "--settings", "W3", "--controllers", "fixed", "--seeds", "1", "--generations", "100000",
                  "--retrain-generations", "1", "--out", str(out), *TINY], run1 / "config.json")
    proc.send_signal(signal.SIGUSR1)
    code, _, err = stop(proc, signal.SIGTERM)
    assert code == 128 + signal.SIGUSR1, err
    assert "SIGUSR1: checkpointing after this generation, then exiting" in err and "SIGTERM" not in err
    assert "grid stopped; every running group checkpointed. Rerun the same command to resume." in err
    assert "Traceback" not in err
    tasks = json.loads((out / "grid.json").read_text())["tasks"]
    assert tasks["coopt/walker3-fixed"]["state"] == "pending"
    state = RunDir(run1).load_checkpoint()
    assert state.generation >= 0 and len(RunDir(run1).read_history()) == state.generation + 1
    assert not (out / "stop-requested").exists() and no_locks_left(out)


def test_stop_flag_records_the_signal_and_its_exit_status():
    with graceful_interrupt() as flag:
        signal.raise_signal(signal.SIGUSR1)
        signal.raise_signal(signal.SIGTERM)  # a second stop signal changes nothing
    assert flag.requested and flag.signum == signal.SIGUSR1 and flag.exit_code == 128 + signal.SIGUSR1
    assert _StopFlag().exit_code == 0
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # handlers given back
