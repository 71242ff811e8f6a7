"""`tvox evolve` on an EvoGym task (Climber-v0) end to end on a tiny budget, and its refusals."""
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import taichi_vox as tv
from taichi_vox import cli
from taichi_vox.evo.champions import load_champion

from cli_helpers import invoke, stop_after_first_generation

EXP = "Climber-v0-5-modular"


def task_args(out, env="Climber-v0", size=5, controller="modular", generations=2):
    return ["evolve", "--env", env, "--size", str(size), "--controller", controller, "--seeds", "1-2",
            "--generations", str(generations), "--population", "3", "--out", str(out),
            "--checkpoint-every", "1", "--arch", "cpu", "--steps", "20"]


@pytest.fixture(scope="module")
def climbed(tmp_path_factory):
    out = tmp_path_factory.mktemp("tasks")
    res = invoke(task_args(out))
    assert res.exit_code == 0, res.output
    return out


def test_task_run_fitness_is_the_episode_return(climbed):
    for seed in (1, 2):
        d = climbed / EXP / f"seed{seed}"
        cfg = json.loads((d / "config.json").read_text())
        assert (cfg["env"], cfg["size"], cfg["steps"], cfg["controller"]) == ("Climber-v0", 5, 20, "modular")
        hist = pd.read_parquet(d / "history.parquet")
        assert hist["generation"].tolist() == [0, 1, 2]
        champ = load_champion(d)
        res = tv.evaluate([champ.body], env="Climber-v0", controller="modular", steps=20, arch="cpu",
                          precision="f64", weights=champ.weights[None])
        assert res.task == "Climber-v0"
        assert res.fitness[0] == pytest.approx(res.episode_return[0], abs=1e-12)
        assert champ.fitness == pytest.approx(float(res.episode_return[0]), abs=1e-9)
        # the champion is the best individual ever evaluated, and the history's best is its fitness
        assert float(hist["best_fitness"].max()) == pytest.approx(champ.fitness, abs=1e-12)


def test_interrupted_task_run_resumes_exactly(climbed, tmp_path, monkeypatch):
    stop_after_first_generation(monkeypatch)
    stopped = tmp_path / "stopped"
    res = invoke(task_args(stopped))
    assert res.exit_code == 0 and "Rerun the same command to resume" in res.output
    assert len(pd.read_parquet(stopped / EXP / "seed1" / "history.parquet")) == 1
    monkeypatch.undo()
    assert invoke(task_args(stopped)).exit_code == 0
    for seed in (1, 2):
        a = pd.read_parquet(climbed / EXP / f"seed{seed}" / "history.parquet")
        b = pd.read_parquet(stopped / EXP / f"seed{seed}" / "history.parquet")
        pd.testing.assert_frame_equal(a.drop(columns="wall_time"), b.drop(columns="wall_time"))
        ca, cb = load_champion(climbed / EXP / f"seed{seed}"), load_champion(stopped / EXP / f"seed{seed}")
        assert np.array_equal(ca.body, cb.body) and ca.fitness == cb.fitness
        assert bool((ca.weights == cb.weights).all())


def _refused(tmp_path, args, *words):
    out = tmp_path / "out"
    res = CliRunner().invoke(cli.main, task_args(out, **args))
    assert res.exit_code != 0 and "Traceback" not in res.output
    error_lines = [line for line in res.output.splitlines() if line.startswith("Error")]
    assert len(error_lines) == 1, res.output
    assert all(w in error_lines[0] for w in words), res.output
    assert not out.exists()  # nothing written


def test_unknown_task_lists_valid_ids(tmp_path):
    _refused(tmp_path, dict(env="Moon-v0"), "Moon-v0", "walker", "bridge", "Climber-v0", "Carrier-v0",
             "Balancer-v1")


def test_task_not_scored_in_the_kernel_is_refused(tmp_path):
    _refused(tmp_path, dict(env="Catcher-v0", size=3), "Catcher-v0 cannot be scored by evaluate", "at random")


def test_size_the_task_cannot_place_is_refused(tmp_path):
    # Climber-v0's robot starts inside a pipe 5 cells wide: 6x6 and larger overlap its wall
    _refused(tmp_path, dict(env="Climber-v0", size=6), "size 6 does not fit Climber-v0", "3..5")


def test_evolve_help_names_short_names_and_task_ids():
    res = invoke(["evolve", "--help"])
    text = " ".join(res.output.split())
    assert "walker" in text and "bridge" in text and "an EvoGym task id" in text
    assert "400 for Climber-v0" in text
