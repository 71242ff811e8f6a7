"""`tvox evolve --controller ppo` (taichi_vox.learn.codesign): a PPO inner loop for the body
search strategies. Bad input is one line and writes nothing; a tiny GA run resumes exactly; a
trained policy stored as a weight row scores its fitness again; afpo and map-elites run too."""
from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.learn.codesign import PolicyLayout
from taichi_vox.learn.policy import StackedActorCritic

from .cli_errors import one_line_error

PACKAGE = Path(__file__).resolve().parents[2] / "taichi_vox"
TINY = ["--env", "Walker-v0", "--size", "3", "--controller", "ppo", "--population", "4", "--seeds", "1",
        "--steps", "40", "--arch", "cpu", "--ppo-timesteps", "2048"]


def invoke(args):
    return CliRunner().invoke(cli.main, ["evolve", *args], catch_exceptions=False)


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("args,words", [
    (["--algorithm", "ga", "--ppo-timesteps", "0"], ("--ppo-timesteps must be positive", "0")),
    (["--algorithm", "ga", "--ppo-timesteps", "-5"], ("--ppo-timesteps must be positive", "-5")),
    (["--algorithm", "innovation-protection"], ("cannot use controller 'ppo'", "nothing to protect")),
])
def test_bad_ppo_input_is_one_line_and_writes_nothing(tmp_path, args, words):
    out = tmp_path / "out"
    base = [a for a in TINY if a not in ("--ppo-timesteps", "2048")]
    result = invoke([*base, "--generations", "2", *args, "--out", str(out)])
    one_line_error(result, *words)
    assert not out.exists()


@pytest.mark.parametrize("args,words", [
    (["--controller", "modular", "--ppo-timesteps", "2048"], ("apply only to --controller ppo", "'modular'")),
    (["--controller", "fixed", "--ppo-preset", "evogym"], ("apply only to --controller ppo", "'fixed'")),
])
def test_ppo_options_need_the_ppo_controller(tmp_path, args, words):
    out = tmp_path / "out"
    result = invoke(["--env", "Walker-v0", "--size", "3", "--generations", "2", "--seeds", "1", *args,
                     "--out", str(out)])
    one_line_error(result, *words)
    assert not out.exists()


def test_the_paper_world_names_its_task_for_ppo():
    """walker is Walker-v0 for a PPO controller, which is scored by the task's return (issue 34)."""
    from taichi_vox.evo.config import EvolutionConfig

    cfg = EvolutionConfig(env="walker", size=3, controller="ppo", generations=1, algorithm="ga", population=3)
    assert cfg.env == "Walker-v0" and cfg.experiment == "Walker-v0-3-ppo-ga" and cfg.setting == "Walker-v0:3"


def test_preset_names_agree():
    from taichi_vox.cli.evolve import PPO_PRESETS as cli_names
    from taichi_vox.evo.config import PPO_PRESETS as evo_names
    from taichi_vox.learn.config import PRESETS

    assert tuple(PRESETS) == tuple(evo_names) == tuple(cli_names)


def test_evo_never_imports_learn():
    """learn.codesign imports evo, so evo must not import learn (no cycle)."""
    offenders = []
    for path in (PACKAGE / "evo").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                mod = ("." * node.level) + (node.module or "")
                if "learn" in mod.split(".") or any(a.name == "learn" for a in node.names):
                    offenders.append(f"{path.name}: {mod}")
            elif isinstance(node, ast.Import):
                offenders += [f"{path.name}: {a.name}" for a in node.names if "taichi_vox.learn" in a.name]
    assert not offenders, offenders


# ---------------------------------------------------------------- a policy as one row

def _masks(widths, D, A):
    obs = torch.zeros(len(widths), D, dtype=torch.bool)
    act = torch.zeros(len(widths), A, dtype=torch.bool)
    for b, (d, a) in enumerate(widths):
        obs[b, :d], act[b, :a] = True, True
    return obs, act


def test_policy_rows_round_trip_across_paddings():
    layout = PolicyLayout(obs_width=12, act_width=5, hidden=(8, 6))
    widths = [(10, 4), (6, 2), (12, 5)]
    src = StackedActorCritic(*_masks(widths, 12, 5), hidden=(8, 6))
    src.initialise([torch.Generator().manual_seed(k) for k in range(3)])
    with torch.no_grad():
        for p in src.parameters():
            p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())) * 0.1)
    rows = layout.rows(src.state_dict())
    assert rows.shape == (3, layout.n_params) and rows.dtype == torch.float64
    # body 1 alone, padded as a batch of its own (6 observation entries, 2 actuators)
    alone = StackedActorCritic(*_masks([widths[1]], 6, 2), hidden=(8, 6))
    layout.load(alone, rows[1:2])
    obs = torch.randn(1, 7, 6)
    big_obs = torch.zeros(3, 7, 12)
    big_obs[1, :, :6] = obs[0]
    mean_src, value_src = src(big_obs)
    mean, value = alone(obs)
    torch.testing.assert_close(mean[0], mean_src[1, :, :2], rtol=1e-6, atol=1e-7)  # matmuls of other widths
    torch.testing.assert_close(value[0], value_src[1], rtol=1e-6, atol=1e-7)
    assert torch.equal(alone.log_std[0], src.log_std[1, :2])
    assert torch.equal(layout.rows(alone.state_dict()), rows[1:2])  # padding never enters a row
    with pytest.raises(ValueError, match="does not fit the layout"):
        PolicyLayout(obs_width=8, act_width=5, hidden=(8, 6)).rows(src.state_dict())


def test_layout_is_the_widest_body_of_the_size():
    """Walker-v0 observes the COM velocity (2) and every point relative to the COM (2 per point);
    a full s x s body has (s + 1)^2 points and s * s actuators."""
    for size, obs in ((3, 2 + 2 * 16), (5, 2 + 2 * 36)):
        layout = PolicyLayout.of("Walker-v0", size, (64, 64))
        assert (layout.obs_width, layout.act_width) == (obs, size * size)
        n = 2 * (obs * 64 + 64 + 64 * 64 + 64) + (64 * size * size + 2 * size * size) + (64 + 1)
        assert layout.n_params == n


# ---------------------------------------------------------------- end to end

def _history(run_dir):
    return pd.read_parquet(run_dir / "history.parquet").drop(columns=["wall_time"])


@pytest.mark.slow
def test_ga_with_ppo_resumes_exactly(tmp_path):
    """Generations 0..3 uninterrupted against: stopped after generation 1 (run_codesign with
    should_stop), then the same `tvox evolve` command, which resumes. History (less wall time),
    champion, champion weights and the checkpointed population are equal; the champion's stored
    policy scores its fitness again."""
    from taichi_vox.evo import EvolutionConfig, default_run_dirs
    from taichi_vox.learn.codesign import evaluate_rows, run_codesign

    args = [*TINY, "--algorithm", "ga", "--generations", "3", "--checkpoint-every", "1"]
    whole = invoke([*args, "--out", str(tmp_path / "whole")])
    assert whole.exit_code == 0, whole.output

    config = EvolutionConfig(env="Walker-v0", size=3, controller="ppo", generations=3, seeds=(1,), population=4,
                             checkpoint_every=1, arch="cpu", steps=40, algorithm="ga", ppo_timesteps=2048)
    dirs = default_run_dirs(tmp_path / "split", config)
    calls = []
    (partial,) = run_codesign(config, dirs, should_stop=lambda: calls.append(1) or len(calls) >= 2)
    assert partial.generation == 1
    resumed = invoke([*args, "--out", str(tmp_path / "split")])
    assert resumed.exit_code == 0, resumed.output

    a, b = default_run_dirs(tmp_path / "whole", config)[0], dirs[0]
    pd.testing.assert_frame_equal(_history(a), _history(b))
    assert len(_history(a)) == 4
    assert json.loads((a / "champion.json").read_text()) == json.loads((b / "champion.json").read_text())
    wa, wb = torch.load(a / "champion.pt"), torch.load(b / "champion.pt")
    assert torch.equal(wa, wb) and wa.abs().sum() > 0
    assert torch.equal(torch.load(a / "checkpoint" / "weights.pt"), torch.load(b / "checkpoint" / "weights.pt"))
    np.testing.assert_array_equal(np.load(a / "checkpoint" / "population.npz")["bodies"],
                                  np.load(b / "checkpoint" / "population.npz")["bodies"])
    stored = json.loads((a / "config.json").read_text())
    assert stored["ppo"]["total_timesteps"] == 2048 and stored["ppo"]["max_episode_steps"] == 40

    champion = json.loads((a / "champion.json").read_text())
    again = evaluate_rows(config, [np.asarray(champion["body"])], wa[None])
    assert again[0] == pytest.approx(champion["fitness"], rel=1e-9, abs=1e-12)
    assert np.isfinite(evaluate_rows(config, [np.asarray(champion["body"])], wa[None], deterministic=False)).all()


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["afpo", "map-elites"])
def test_other_strategies_train_with_ppo(tmp_path, algorithm):
    result = invoke([*TINY, "--algorithm", algorithm, "--population", "3", "--generations", "1",
                     "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    (run_dir,) = [p.parent for p in tmp_path.rglob("history.parquet")]
    history = pd.read_parquet(run_dir / "history.parquet")
    assert list(history["generation"]) == [0, 1]
    assert history["evaluations"].iloc[-1] == 3 + 4  # P initial bodies, then P + 1 new ones, all trained
    assert np.isfinite(history["best_fitness"]).all()
    suffix = "" if algorithm == "afpo" else f"-{algorithm}"  # afpo's experiments carry no suffix
    assert run_dir.name == "seed1" and run_dir.parent.name == f"Walker-v0-3-ppo{suffix}"


def test_only_ppo_runs_record_ppo_settings():
    """Other controllers' config.json stay as before (their runs resume as before)."""
    from taichi_vox.evo import EvolutionConfig

    plain = EvolutionConfig(env="Walker-v0", size=3, controller="modular", generations=2).run_config(1)
    assert not any(k.startswith("ppo") for k in plain)
    ppo = EvolutionConfig(env="Walker-v0", size=3, controller="ppo", generations=2, algorithm="ga",
                          ppo_timesteps=2048).run_config(1)
    assert (ppo["ppo_timesteps"], ppo["ppo_preset"]) == (2048, "tvox")
    with pytest.raises(ValueError, match="applies only to controller 'ppo'"):
        EvolutionConfig(env="Walker-v0", size=3, controller="global", generations=2, ppo_timesteps=10)
    with pytest.raises(ValueError, match="mode 'retrain'"):
        EvolutionConfig(env="Walker-v0", size=3, controller="ppo", generations=2, mode="retrain")
