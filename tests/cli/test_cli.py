"""The tvox commands end to end on tiny budgets (click's runner, CPU)."""
import json
import shutil

import pandas as pd
import pytest
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.evo.storage import HISTORY_COLUMNS

from cli_helpers import invoke, stop_after_first_generation

TINY = ["--arch", "cpu", "--steps", "20"]


def evolve_args(out, controller="fixed", generations=3):
    return ["evolve", "--env", "walker", "--size", "4", "--controller", controller, "--seeds", "1-2",
            "--generations", str(generations), "--out", str(out), "--checkpoint-every", "1", *TINY]


@pytest.fixture(scope="module")
def evolved(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    for controller in ("fixed", "modular"):
        res = invoke(evolve_args(out, controller))
        assert res.exit_code == 0, res.output
    return out


def test_evolve_writes_every_run_file(evolved):
    for setting in ("walker4-fixed", "walker4-modular"):
        for seed in (1, 2):
            d = evolved / setting / f"seed{seed}"
            for name in ("config.json", "history.parquet", "champion.json", "champion.pt"):
                assert (d / name).stat().st_size > 0
            assert len(pd.read_parquet(d / "history.parquet")) == 4  # generations 0..3
            assert json.loads((d / "config.json").read_text())["seed"] == seed


def test_retrain_and_evaluate_from_champions(evolved, tmp_path):
    res = invoke(["retrain", "--from-champions", str(evolved), "--generations", "2",
                  "--out", str(tmp_path / "re"), *TINY])
    assert res.exit_code == 0, res.output
    for source in ("walker4-fixed", "walker4-modular"):
        d = tmp_path / "re" / f"{source}-retrain-modular" / "seed1"
        cfg = json.loads((d / "config.json").read_text())
        assert cfg["mode"] == "retrain" and cfg["source"] == source
        champ = json.loads((evolved / source / "seed1" / "champion.json").read_text())
        assert cfg["body"] == champ["body"]
        assert (d / "champion.pt").stat().st_size > 0
    table = tmp_path / "fixed.csv"
    res = invoke(["evaluate", "--from-champions", str(evolved), "--controller", "fixed",
                  "--out", str(table), "--arch", "cpu", "--steps", "20"])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(table)
    assert len(df) == 4 and set(df.run_controller) == {"fixed", "modular"}
    fixed_rows = df[df.run_controller == "fixed"]
    assert fixed_rows.fitness.tolist() == pytest.approx(fixed_rows.evolved_fitness.tolist())


def test_interrupted_evolve_resumes_to_the_same_result(tmp_path, monkeypatch):
    straight = tmp_path / "straight"
    assert invoke(evolve_args(straight)).exit_code == 0

    stop_after_first_generation(monkeypatch)
    stopped = tmp_path / "stopped"
    res = invoke(evolve_args(stopped))
    assert res.exit_code == 0 and "Rerun the same command to resume" in res.output
    # stopped right after the initial population (generation 0) was evaluated
    assert len(pd.read_parquet(stopped / "walker4-fixed" / "seed1" / "history.parquet")) == 1
    monkeypatch.undo()
    assert invoke(evolve_args(stopped)).exit_code == 0
    for seed in (1, 2):
        a = pd.read_parquet(straight / "walker4-fixed" / f"seed{seed}" / "history.parquet")
        b = pd.read_parquet(stopped / "walker4-fixed" / f"seed{seed}" / "history.parquet")
        pd.testing.assert_frame_equal(a.drop(columns="wall_time"), b.drop(columns="wall_time"))
        ca = json.loads((straight / "walker4-fixed" / f"seed{seed}" / "champion.json").read_text())
        cb = json.loads((stopped / "walker4-fixed" / f"seed{seed}" / "champion.json").read_text())
        assert ca["body"] == cb["body"] and ca["fitness"] == cb["fitness"]


def test_user_errors_are_one_line_without_traceback(tmp_path):
    runner = CliRunner()
    res = runner.invoke(cli.main, ["retrain", "--from-champions", str(tmp_path)])
    assert res.exit_code != 0 and "no coopt champions found" in res.output and "Traceback" not in res.output
    res = runner.invoke(cli.main, ["evolve", "--env", "walker", "--size", "4", "--controller", "fixed",
                                   "--seeds", "3-1", "--out", str(tmp_path)])
    assert res.exit_code != 0 and "is not a seed list" in res.output
    res = runner.invoke(cli.main, ["evolve", "--env", "moon", "--size", "4", "--controller", "fixed"])
    assert res.exit_code != 0 and "moon" in res.output
    res = runner.invoke(cli.main, ["evolve", "--env", "walker", "--size", "12", "--controller", "fixed"])
    assert res.exit_code != 0 and "12" in res.output


def test_config_mismatch_is_refused(tmp_path):
    assert invoke(evolve_args(tmp_path, generations=1)).exit_code == 0
    res = CliRunner().invoke(cli.main, ["evolve", "--env", "walker", "--size", "4", "--controller", "fixed",
                                        "--seeds", "1-2", "--generations", "1", "--out", str(tmp_path),
                                        "--arch", "cpu", "--steps", "25"])
    assert res.exit_code != 0 and "different configuration" in res.output


def test_help_lists_every_command():
    res = CliRunner().invoke(cli.main, ["--help"])
    for name in ("evolve", "retrain", "evaluate", "figures", "render", "simulate"):
        assert name in res.output


def test_figures_and_render_from_the_runs(evolved, tmp_path):
    retrained = tmp_path / "re"
    assert invoke(["retrain", "--from-champions", str(evolved), "--generations", "1",
                   "--out", str(retrained), *TINY]).exit_code == 0
    figs = tmp_path / "figs"
    res = invoke(["figures", str(evolved), str(retrained), "--out", str(figs)])
    assert res.exit_code == 0, res.output
    for name in ("fitness_over_time", "diversity_over_time", "final_fitness", "generations_to_85", "tsne",
                 "champion_bodies", "retrain"):
        for ext in ("png", "pdf"):
            assert (figs / f"{name}.{ext}").stat().st_size > 0
    summary = pd.read_csv(figs / "summary.csv")
    assert {"figure", "setting", "group", "p_value", "mark"} <= set(summary.columns) and len(summary)
    assert "skipped" not in res.output
    # runs without diversity columns: the figure is skipped with a note, the others drawn
    old = tmp_path / "old"
    for seed in (1, 2):
        src = evolved / "walker4-fixed" / f"seed{seed}"
        shutil.copytree(src, old / f"seed{seed}")
        h = pd.read_parquet(src / "history.parquet")
        h[[c for c in h.columns if c in HISTORY_COLUMNS]].to_parquet(old / f"seed{seed}" / "history.parquet")
    res = invoke(["figures", str(old), "--out", str(tmp_path / "old_figs")])
    assert res.exit_code == 0, res.output
    assert "skipped diversity_over_time: no run records diversity" in res.output
    assert (tmp_path / "old_figs" / "fitness_over_time.png").exists()
    assert not (tmp_path / "old_figs" / "diversity_over_time.png").exists()
    out = tmp_path / "render"
    res = invoke(["render", str(evolved / "walker4-modular" / "seed1"), "--frames", "5", "--gif",
                  "--out", str(out), *TINY])
    assert res.exit_code == 0, res.output
    assert (out / "timelapse.png").stat().st_size > 0 and (out / "episode.gif").stat().st_size > 0
    res = CliRunner().invoke(cli.main, ["figures", str(tmp_path / "render")])
    assert res.exit_code != 0 and "Traceback" not in res.output
    res = CliRunner().invoke(cli.main, ["render", str(tmp_path / "render")])
    assert res.exit_code != 0 and "cannot read the champion" in res.output


def test_render_of_an_experiment_folder_names_its_runs(evolved):
    res = invoke(["render", str(evolved / "walker4-fixed"), *TINY])
    assert res.exit_code != 0
    line = res.output.strip().splitlines()[-1]
    assert "holds 2 runs, not one" in line and "seed1, seed2" in line and "tvox render" in line, res.output
