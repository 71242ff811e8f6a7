"""What a user of the commands sees when a run directory is busy or the disk fails: one line, a
non-zero exit, and (disk) a rerun that resumes to the uninterrupted result."""
import errno
import json
import os
import subprocess
import sys

import pandas as pd
import pytest
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.evo import RunDir
from taichi_vox.evo.storage import lock_table

from cli_helpers import invoke

TINY = ["--arch", "cpu", "--steps", "20"]


def evolve_args(out, generations=3):
    return ["evolve", "--env", "walker", "--size", "3", "--controller", "fixed", "--seeds", "1-2",
            "--generations", str(generations), "--out", str(out), "--checkpoint-every", "1", *TINY]


def one_error_line(res, *words):
    """The command failed with exactly one error line, its last (progress lines may precede it)."""
    assert res.exit_code != 0 and "Traceback" not in res.output
    lines = res.output.strip().splitlines()
    errors = [l for l in lines if "Error" in l or "error" in l]
    assert errors == [lines[-1]] and lines[-1].startswith("Error: "), res.output
    for w in words:
        assert w in lines[-1], lines[-1]
    return lines[-1]


def test_second_evolve_on_a_live_run_is_refused_naming_the_holder(tmp_path):
    run = tmp_path / "runs" / "walker3-fixed" / "seed2"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from taichi_vox.evo.storage import RunDir\n"
         "with RunDir(sys.argv[1]).lock():\n    print('held', flush=True); time.sleep(60)", str(run)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        res = CliRunner().invoke(cli.main, evolve_args(tmp_path / "runs"))
        one_error_line(res, "is being written by another process", f"PID {holder.pid}", "host ", str(run))
    finally:
        holder.kill()
        holder.wait()
    seed1 = tmp_path / "runs" / "walker3-fixed" / "seed1"
    assert not seed1.exists()  # refused before anything was written
    # once the holder is gone (killed: its lock stays behind), the run goes ahead
    assert (run / RunDir.LOCK).exists()
    res = invoke(evolve_args(tmp_path / "runs", generations=1))
    assert res.exit_code == 0, res.output
    assert not (run / RunDir.LOCK).exists()


def test_evaluate_refuses_a_table_being_written(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    with lock_table(src / "evaluate-fixed.csv"):
        res = CliRunner().invoke(cli.main, ["evaluate", "--from-champions", str(src), *TINY])
    one_error_line(res, "being written by another process", f"PID {os.getpid()}", "evaluate-fixed.csv.lock")


def test_full_disk_during_evolve_is_one_line_and_the_rerun_resumes_exactly(tmp_path, monkeypatch):
    straight = tmp_path / "straight"
    assert invoke(evolve_args(straight)).exit_code == 0

    real = os.replace
    calls = []

    def replace(src, dst, *a, **k):  # the fifth history write (seed 1, generation 2) hits a full disk
        if os.path.basename(str(dst)) == "history.parquet":
            calls.append(dst)
            if len(calls) == 5:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    faulted = tmp_path / "faulted"
    res = CliRunner().invoke(cli.main, evolve_args(faulted))
    line = one_error_line(res, "cannot write", "history.parquet", "No space left on device (ENOSPC)",
                          "rerun the same command to resume")
    assert "Traceback" not in res.output and str(faulted / "walker3-fixed" / "seed1") in line
    monkeypatch.undo()
    assert RunDir(faulted / "walker3-fixed" / "seed1").load_checkpoint().generation == 1
    assert not list(faulted.rglob(RunDir.LOCK))
    assert invoke(evolve_args(faulted)).exit_code == 0  # space freed: the same command resumes
    for seed in (1, 2):
        a = pd.read_parquet(straight / "walker3-fixed" / f"seed{seed}" / "history.parquet")
        b = pd.read_parquet(faulted / "walker3-fixed" / f"seed{seed}" / "history.parquet")
        pd.testing.assert_frame_equal(a.drop(columns="wall_time"), b.drop(columns="wall_time"))
        ca = json.loads((straight / "walker3-fixed" / f"seed{seed}" / "champion.json").read_text())
        cb = json.loads((faulted / "walker3-fixed" / f"seed{seed}" / "champion.json").read_text())
        assert ca == cb


def test_read_only_output_directory_is_one_line(tmp_path, monkeypatch):
    """As root a chmod'ed directory still takes writes, so the read-only filesystem is injected
    where the lock file and run files are created (os.open / os.mkdir raise EROFS)."""
    real_mkdir = os.mkdir

    def mkdir(path, *a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    monkeypatch.setattr(os, "mkdir", mkdir)
    res = CliRunner().invoke(cli.main, evolve_args(tmp_path / "ro"))
    one_error_line(res, "Read-only file system", str(tmp_path / "ro"))
    monkeypatch.setattr(os, "mkdir", real_mkdir)
    assert not (tmp_path / "ro").exists()
