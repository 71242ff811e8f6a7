"""`tvox landscape` end to end: exact resume after kill -9, one-line refusals of bad input."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from taichi_vox.evo.storage import LandscapeDir

from cli_helpers import invoke

# 2 chunks of 2 bodies, 6 generations of 50-step episodes: about a second a chunk, so a kill lands mid-chunk
RESUMABLE = ["landscape", "--sample", "4", "--seeds", "3", "--chunk-size", "2", "--generations", "6",
             "--population", "4", "--steps", "50", "--checkpoint-every", "1", "--arch", "cpu", "--no-figures"]


def _tvox(args):
    return subprocess.Popen([sys.executable, "-c", "from taichi_vox.cli import main; main()", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _checkpointed(work) -> bool:
    return work.is_dir() and any(p.name == "state.json" for p in work.rglob("state.json"))


@pytest.mark.slow
def test_a_run_killed_mid_chunk_resumes_to_the_uninterrupted_result(tmp_path):
    straight = tmp_path / "straight"
    assert invoke([*RESUMABLE, "--out", str(straight)]).exit_code == 0

    killed = tmp_path / "killed"
    store = LandscapeDir(killed)
    proc = _tvox([*RESUMABLE, "--out", str(killed)])
    deadline = time.monotonic() + 240
    while not (store.has_chunk(0) and _checkpointed(store.work_dir(1))):
        assert proc.poll() is None, f"finished before it could be killed: {proc.stderr.read()}"
        assert time.monotonic() < deadline, "no checkpoint of the second chunk within 240 s"
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    assert not store.has_chunk(1) and not store.has_merged()
    first_chunk = store.chunk_path(0).stat().st_mtime_ns

    res = invoke([*RESUMABLE, "--out", str(killed)])
    assert res.exit_code == 0, res.output
    assert store.chunk_path(0).stat().st_mtime_ns == first_chunk  # the finished chunk was skipped
    pd.testing.assert_frame_equal(store.read(), LandscapeDir(straight).read())


TINY = ["--sample", "3", "--generations", "1", "--population", "2", "--steps", "10", "--arch", "cpu"]


@pytest.mark.parametrize("args, message", [
    (["--size", "4", "--generations", "1"], "size 4: the 4x4 box holds 5^16"),
    (["--size", "6", "--sample", "3"], "size must be in 3..5"),
    (["--sample", "3", "--shard", "0/3"], "--shard '0/3'"),
    (["--sample", "3", "--shard", "4/3"], "--shard '4/3'"),
    (["--sample", "3", "--shard", "x"], "--shard 'x'"),
    (["--sample", "2000000"], "more than the 1,305,840"),
    (["--sample", "3", "--shards", "2"], "--shards runs shards on Ray"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "out"
    res = invoke(["landscape", *args, "--out", str(out)])
    assert res.exit_code != 0
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and message in lines[0], res.output
    assert not out.exists()


def test_a_finished_run_is_not_redone_and_another_plan_is_refused(tmp_path):
    out = tmp_path / "out"
    res = invoke(["landscape", *TINY, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "3 bodies" in res.output and (out / "figures" / "landscape_distribution.png").is_file()
    merged = (out / "landscape.parquet").stat().st_mtime_ns
    assert invoke(["landscape", *TINY, "--out", str(out)]).exit_code == 0
    assert (out / "landscape.parquet").stat().st_mtime_ns == merged
    res = invoke(["landscape", *TINY[:-4], "--steps", "11", "--arch", "cpu", "--out", str(out)])
    assert res.exit_code != 0 and "another plan (steps: stored 10, requested 11)" in res.output



def _champion_run(path, body, seed):
    """A co-optimisation run directory holding only its config and champion (hand-made)."""
    import torch

    from taichi_vox.evo.storage import Champion, RunDir

    rd = RunDir(path)
    rd.write_config({"env": "walker", "size": 3, "controller": "fixed", "seed": seed, "mode": "coopt"})
    rd.write_champion(Champion(np.asarray(body), torch.zeros(0, dtype=torch.float64), 5.0, 1, 0))


def test_co_optimisation_champions_get_the_landscape_protocol(tmp_path):
    runs = tmp_path / "runs" / "walker3-fixed"
    _champion_run(runs / "seed1", [[0, 0, 0], [3, 4, 0], [3, 1, 2]], 1)  # a landscape body
    _champion_run(runs / "seed2", [[0, 0, 0], [0, 0, 0], [3, 4, 1]], 2)  # 2 actuators: co-opt allows it
    _champion_run(runs / "seed3", [[0, 0, 0], [3, 4, 0], [3, 1, 2]], 3)  # the same body again
    out = tmp_path / "ranked"
    res = invoke(["landscape", "--from-champions", str(tmp_path / "runs"), *TINY[2:], "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert f"left out 1 champion bodies with fewer than 3 voxels or actuators (not landscape bodies): ids " \
           f"{int('000000341', 5)}" in res.output
    assert LandscapeDir(out).read()["body_id"].unique().tolist() == [int("000340312", 5)]
    assert LandscapeDir(out).read_plan()["bodies"] == [int("000340312", 5)]
    res = invoke(["landscape", "--from-champions", str(tmp_path / "runs"), *TINY, "--out", str(tmp_path / "both")])
    assert res.exit_code != 0 and "either --sample or the bodies" in res.output
