"""`tvox ppo`: bad input is one line and writes nothing; a tiny run writes its three files and a
rerun resumes (here: finds the run finished) instead of training again."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import torch
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.learn.config import TVOX_PRESET

from .cli_errors import one_line_error, usage_error

BIPED = [[3, 3, 3], [3, 0, 3]]


def invoke(args):
    return CliRunner().invoke(cli.main, ["ppo", *args], catch_exceptions=False)


@pytest.fixture
def body_file(tmp_path):
    path = tmp_path / "biped.json"
    path.write_text(json.dumps(BIPED))
    return path


@pytest.mark.parametrize("content,words", [
    (b"not a numpy file", ("cannot read a body",)),
    (None, ("no such body file",)),
])
def test_unreadable_body_file(tmp_path, content, words):
    path = tmp_path / "robot.npz"
    if content is not None:
        path.write_bytes(content)
    out = tmp_path / "out"
    result = invoke(["--env", "Walker-v0", "--body", str(path), "--timesteps", "100", "--out", str(out)])
    one_line_error(result, str(path), *words)
    assert not out.exists()


def test_body_the_task_cannot_place(tmp_path):
    path = tmp_path / "wide.npy"
    np.save(path, np.full((8, 8), 3))  # Climber-v0's pipe is narrower than 8 voxels
    out = tmp_path / "out"
    result = invoke(["--env", "Climber-v0", "--body", str(path), "--timesteps", "100", "--out", str(out)])
    one_line_error(result, "Climber-v0 cannot place", "overlaps")
    assert not out.exists()


def test_unsimulable_body_in_a_bodies_list(tmp_path):
    path = tmp_path / "bodies.json"
    path.write_text(json.dumps([BIPED, [[3, 0, 3]]]))  # the second is not connected
    out = tmp_path / "out"
    result = invoke(["--env", "Walker-v0", "--bodies", str(path), "--timesteps", "100", "--out", str(out)])
    one_line_error(result, "bodies.json[1]", "not 4-connected")
    assert not out.exists()


@pytest.mark.parametrize("timesteps", ["0", "-5"])
def test_non_positive_timesteps(body_file, tmp_path, timesteps):
    out = tmp_path / "out"
    result = invoke(["--env", "Walker-v0", "--body", str(body_file), "--timesteps", timesteps, "--out", str(out)])
    usage_error(result, "--timesteps", "x>=1")
    assert not out.exists()


def test_unknown_task(body_file, tmp_path):
    out = tmp_path / "out"
    result = invoke(["--env", "Walker-v9", "--body", str(body_file), "--timesteps", "100", "--out", str(out)])
    usage_error(result, "unknown env 'Walker-v9'", "did you mean Walker-v0")
    assert not out.exists()


def test_tiny_run_writes_its_files_and_reruns_without_training(tmp_path):
    """EvoGym's saved .npz body, 2 envs, 64 timesteps: summary.json, history.parquet, policy.pt."""
    body = tmp_path / "robot.npz"
    structure = np.array(BIPED, dtype=float)
    from taichi_vox.envs.body_utils import get_full_connectivity

    np.savez(body, structure, get_full_connectivity(structure))
    out = tmp_path / "run"
    args = ["--env", "Walker-v0", "--body", str(body), "--timesteps", "64", "--envs-per-body", "2",
            "--arch", "cpu", "--out", str(out)]
    first = invoke(args)
    assert first.exit_code == 0, first.output
    summary = json.loads((out / "summary.json").read_text())
    one_rollout = 2 * TVOX_PRESET.n_steps  # one rollout of 2 envs covers the 64 timesteps
    assert summary["num_envs"] == 2 and summary["timesteps"] == one_rollout
    assert len(summary["eval_return"]) == 1 and np.isfinite(summary["eval_return"][0])
    assert summary["env_steps_per_s"] > 0
    history = pd.read_parquet(out / "history.parquet")
    assert list(history.timesteps) == [one_rollout] and history.eval_return.notna().all()
    policy = torch.load(out / "policy.pt", weights_only=False)
    assert set(policy) >= {"final", "best", "config", "obs_mask", "act_mask"}
    again = invoke(args)
    assert again.exit_code == 0
    assert json.loads((out / "summary.json").read_text())["resumed"] is True
    changed = invoke([*args[:-4], "--seeds", "3", "--arch", "cpu", "--out", str(out)])
    one_line_error(changed, "holds another PPO run", "seed")


def test_help_states_the_presets_own_settings():
    """The presets' help is made from the presets (it once said 16 envs per body, minibatch 128,
    two tunings after they had changed)."""
    from taichi_vox.learn.config import EVOGYM_PRESET

    for command, flag in (("ppo", "--preset"), ("evolve", "--ppo-preset")):
        text = " ".join(CliRunner().invoke(cli.main, [command, "--help"]).output.split())
        for config in (TVOX_PRESET, EVOGYM_PRESET):
            assert f"{config.n_steps} steps per body, minibatch {config.batch_size}" in text, (command, flag)
        assert f"{TVOX_PRESET.envs_per_body} envs x" in text
