"""`tvox ppo --out D` as evolve's run directories: a second writer on a live D is refused naming
the holder; SIGTERM or SIGUSR1 checkpoints and exits, and the rerun ends where an uninterrupted run
ends; a full disk is one line and the rerun resumes to the same result; a writer whose lock was
taken over stops at its next write and writes nothing more.

Tiny budgets: the tvox preset with 2 environments per body, 32-step rollouts (64 timesteps per
update), 4 or 5 updates on Walker-v0's biped.
"""
from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys

import pandas as pd
import pytest
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.learn import run as ppo_run
from taichi_vox.learn.ppo import PPOTrainer
from taichi_vox.learn.storage import PPODir

from .cli_errors import one_line_error

BIPED = [[3, 3, 3], [3, 0, 3]]
UPDATES = 4
TIMESTEPS = UPDATES * 2 * 32  # 2 envs x 32 steps per update


@pytest.fixture(scope="module")
def body_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("body") / "biped.json"
    path.write_text(json.dumps(BIPED))
    return path


def ppo_args(body, out, timesteps=TIMESTEPS):
    return ["ppo", "--env", "Walker-v0", "--body", str(body), "--timesteps", str(timesteps), "--envs-per-body", "2",
            "--arch", "cpu", "--out", str(out)]


def invoke(args):
    return CliRunner().invoke(cli.main, args, catch_exceptions=False)


@pytest.fixture(scope="module")
def straight(body_file, tmp_path_factory):
    """The uninterrupted run that every interrupted one must end equal to."""
    out = tmp_path_factory.mktemp("straight") / "run"
    res = invoke(ppo_args(body_file, out))
    assert res.exit_code == 0, res.output
    return out


def assert_same_results(a, b):
    """summary.json's returns and history.parquet (less the wall times) equal, bit for bit."""
    sa, sb = json.loads((a / "summary.json").read_text()), json.loads((b / "summary.json").read_text())
    for key in ("eval_return", "final_eval_return", "timesteps", "env_steps"):
        assert sa[key] == sb[key], key
    ha, hb = pd.read_parquet(a / "history.parquet"), pd.read_parquet(b / "history.parquet")
    pd.testing.assert_frame_equal(ha.drop(columns="wall_time"), hb.drop(columns="wall_time"))


def error_line(result, *words):
    """Failed with one error line, the last (progress lines of the updates before may precede it)."""
    assert result.exit_code != 0 and "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert [ln for ln in lines if "Error" in ln or "error" in ln] == [lines[-1]], result.output
    assert lines[-1].startswith("Error: "), result.output
    for w in words:
        assert w in lines[-1], lines[-1]


def snapshot(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def after_update(monkeypatch, n, action):
    """Run `action(trainer)` once, right after the trainer's `n`-th update of this process."""
    real = PPOTrainer.step
    done = []

    def step(self):
        real(self)
        if self.updates == n and not done:
            done.append(n)
            action(self)
    monkeypatch.setattr(PPOTrainer, "step", step)
    return done


def test_second_writer_is_refused_naming_the_holder(body_file, tmp_path):
    out = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from taichi_vox.learn.storage import PPODir\n"
         "with PPODir(sys.argv[1]).lock():\n    print('held', flush=True); time.sleep(60)", str(out)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        res = CliRunner().invoke(cli.main, ppo_args(body_file, out))
        one_line_error(res, "is being written by another process", f"PID {holder.pid}",
                       f"host {socket.gethostname()}", str(out / PPODir.LOCK))
        assert sorted(p.name for p in out.iterdir()) == [PPODir.LOCK]  # nothing written beside it
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGUSR1])
def test_a_stop_signal_checkpoints_and_the_rerun_equals_an_uninterrupted_run(
        body_file, tmp_path, monkeypatch, straight, signum):
    out = tmp_path / "run"
    sent = after_update(monkeypatch, 2, lambda trainer: os.kill(os.getpid(), signum))
    res = invoke(ppo_args(body_file, out))
    assert sent and res.exit_code == 128 + signum, res.output
    assert f"stopped at {2 * 64} timesteps per body; checkpoint saved" in res.output
    assert not (out / "summary.json").exists() and not (out / PPODir.LOCK).exists()
    assert PPODir(out).load_checkpoint()["updates"] == 2
    monkeypatch.undo()
    again = invoke(ppo_args(body_file, out))
    assert again.exit_code == 0, again.output
    assert json.loads((out / "summary.json").read_text())["resumed"] is True
    assert_same_results(straight, out)


@pytest.mark.parametrize("name, n", [("checkpoint.pt", 3), ("summary.json", 1)])
def test_full_disk_is_one_line_and_the_rerun_resumes_to_the_clean_result(
        body_file, tmp_path, monkeypatch, straight, name, n):
    """The n-th write of `name` meets ENOSPC (checkpoints after every update: the third one
    fails mid-run; summary.json: the last file of a finished run)."""
    monkeypatch.setattr(ppo_run, "CHECKPOINT_EVERY_S", 0.0)
    real, calls = os.replace, []

    def replace(src, dst, *a, **k):
        if os.path.basename(str(dst)) == name:
            calls.append(dst)
            if len(calls) == n:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return real(src, dst, *a, **k)
    monkeypatch.setattr(os, "replace", replace)
    out = tmp_path / "run"
    res = CliRunner().invoke(cli.main, ppo_args(body_file, out))
    error_line(res, "cannot write", str(out / name), "No space left on device (ENOSPC)",
                   "rerun the same command to resume")
    monkeypatch.undo()
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    assert not (out / PPODir.LOCK).exists()
    assert PPODir(out).load_checkpoint()["updates"] == (n - 1 if name == "checkpoint.pt" else UPDATES)
    again = invoke(ppo_args(body_file, out))
    assert again.exit_code == 0, again.output
    assert_same_results(straight, out)


def test_a_writer_whose_lock_was_taken_over_stops_without_writing(body_file, tmp_path, monkeypatch):
    """After update 2 another host takes the lock over (this process seemed gone): the
    checkpoint due after that update is refused in one line, and the directory, the new
    holder's lock file included, is exactly as the takeover left it."""
    monkeypatch.setattr(ppo_run, "CHECKPOINT_EVERY_S", 0.0)
    out = tmp_path / "run"
    lock = out / PPODir.LOCK
    theirs = {"host": "node-elsewhere", "pid": 4242, "pid_start": None, "token": "theirs", "what": "PPO run",
              "since": 0.0}
    at_takeover = {}

    def take_over(trainer):
        lock.write_text(json.dumps(theirs))
        at_takeover.update(snapshot(out))
    after_update(monkeypatch, 2, take_over)
    res = CliRunner().invoke(cli.main, ppo_args(body_file, out))
    error_line(res, "cannot write", str(out / "checkpoint.pt"), f"writer lock {lock} was taken over",
                   "host node-elsewhere, PID 4242", "stops writing there")
    assert "checkpoint.pt" in at_takeover  # update 1's checkpoint was written before
    assert snapshot(out) == at_takeover
