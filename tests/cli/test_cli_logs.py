"""What `tvox` prints into a log (stdout and stderr not terminals), in real processes: no Taichi
banner unless --taichi-banner (also not under -v), one line per progress update, and each
skipped-figure note once."""
import os
import re
import subprocess
import sys

import pandas as pd
import pytest

from taichi_vox.evo.storage import HISTORY_COLUMNS

GENERATIONS = 3


def tvox(*args, env=None, timeout=300):
    """`tvox ARGS` in a fresh process with piped output, as under a scheduler's log."""
    environ = {k: v for k, v in os.environ.items() if k not in ("TVOX_TAICHI_BANNER", "ENABLE_TAICHI_HEADER_PRINT")}
    out = subprocess.run([sys.executable, "-c", "from taichi_vox.cli import main; main()", *args], capture_output=True, text=True,
                         timeout=timeout, env={**environ, **(env or {})})
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout + out.stderr


def evolve_args(out):
    return ["evolve", "--env", "walker", "--size", "4", "--controller", "fixed", "--seeds", "1-2",
            "--generations", str(GENERATIONS), "--out", str(out), "--arch", "cpu", "--steps", "20"]


@pytest.fixture(scope="module")
def evolved(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    return out, tvox("-v", *evolve_args(out))


def test_no_taichi_banner_by_default_nor_under_verbose(evolved):
    _, log = evolved
    assert "[Taichi]" not in log and "Starting on arch" not in log


def test_one_line_per_progress_update_in_a_log(evolved):
    _, log = evolved
    updates = [line for line in log.splitlines() if re.match(r"walker4-fixed: \d+/3 gen", line)]
    assert [u.split()[1] for u in updates] == [f"{g}/3" for g in range(GENERATIONS + 1)]  # generation 0 is the first population
    assert "\r" not in log


def test_the_banner_when_asked(tmp_path):
    log = tvox("--taichi-banner", "simulate", "--env", "walker", "--arch", "cpu", "--steps", "20")
    assert "[Taichi] Starting on arch=x64" in log


def test_each_skipped_figure_note_is_printed_once(evolved, tmp_path):
    runs, _ = evolved
    old = tmp_path / "old"
    for seed in (1, 2):  # runs written before the diversity columns existed
        src = runs / "walker4-fixed" / f"seed{seed}"
        dst = old / f"seed{seed}"
        dst.mkdir(parents=True)
        for f in src.iterdir():
            if f.is_file():
                (dst / f.name).write_bytes(f.read_bytes())
        h = pd.read_parquet(src / "history.parquet")
        h[[c for c in h.columns if c in HISTORY_COLUMNS]].to_parquet(dst / "history.parquet")
    log = tvox("figures", str(old), "--out", str(tmp_path / "figs"))
    assert log.count("diversity_over_time") == 1, log
    assert "skipped diversity_over_time: no run records diversity" in log
