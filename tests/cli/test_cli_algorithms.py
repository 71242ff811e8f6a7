"""`tvox evolve --algorithm` and `tvox grid --algorithms`: run directories and config.json name the
algorithm (AFPO's stay as they were), retraining a non-AFPO run's champions keeps their algorithm
in names and groups, the figures draw the MAP-Elites archive and the report labels algorithms,
and an unknown algorithm is refused in one line before anything is written."""
import json

import pandas as pd
import pytest

from taichi_vox.analysis import load_runs, make_all_figures
from taichi_vox.analysis.report import strategies_table
from taichi_vox.cli.options import ALGORITHM_HELP
from taichi_vox.evo.settings import ALGORITHM_NAMES

from cli_helpers import invoke

TINY = ["--arch", "cpu", "--steps", "10", "--seeds", "1-2", "--generations", "2", "--population", "3"]


def evolve(out, algorithm=None, controller="fixed"):
    args = ["evolve", "--env", "walker", "--size", "3", "--controller", controller, "--out", str(out), *TINY]
    return invoke(args + (["--algorithm", algorithm] if algorithm else []))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("algorithms")
    for algorithm in (None, "map-elites", "ga"):
        res = evolve(out, algorithm)
        assert res.exit_code == 0, res.output
    return out


def test_run_directories_and_config(runs):
    assert sorted(p.name for p in runs.iterdir()) == ["walker3-fixed", "walker3-fixed-ga", "walker3-fixed-map-elites"]
    for name, algorithm in (("walker3-fixed", "afpo"), ("walker3-fixed-ga", "ga"),
                            ("walker3-fixed-map-elites", "map-elites")):
        config = json.loads((runs / name / "seed1" / "config.json").read_text())
        assert config["algorithm"] == algorithm
    h = pd.read_parquet(runs / "walker3-fixed-map-elites" / "seed1" / "history.parquet")
    assert {"archive_coverage", "qd_score"} <= set(h.columns) and len(h) == 3
    assert "qd_score" not in pd.read_parquet(runs / "walker3-fixed" / "seed1" / "history.parquet").columns


@pytest.mark.slow  # every figure on 6 runs: ~25 s here
def test_figures_and_report_are_labelled_by_algorithm(runs, tmp_path):
    data = load_runs(runs)
    assert sorted(data.runs["group"].unique()) == ["fixed", "fixed (ga)", "fixed (map-elites)"]
    out = make_all_figures(runs, tmp_path / "figures", n_boot=20)
    assert "archive_heatmap" in out["files"] and (tmp_path / "figures" / "archive_heatmap.png").stat().st_size > 0
    summary = pd.read_csv(out["summary"])
    assert {"fixed", "fixed (ga)", "fixed (map-elites)"} <= set(summary.loc[summary.figure == "final_fitness", "group"])
    table = strategies_table(data)
    assert table[["controller", "algorithm"]].values.tolist() == [["fixed", "afpo"], ["fixed", "ga"],
                                                                   ["fixed", "map-elites"]]
    me = table[table.algorithm == "map-elites"].iloc[0]
    assert 0 < me["archive_coverage"] <= 1 and pd.notna(me["qd_score"])
    assert pd.isna(table[table.algorithm == "afpo"].iloc[0]["p_vs_afpo"])


def test_retraining_a_map_elites_run_keeps_its_algorithm_in_names(runs, tmp_path):
    res = invoke(["retrain", "--from-champions", str(runs / "walker3-fixed-map-elites"), "--generations", "1",
                  "--population", "3", "--arch", "cpu", "--steps", "10", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    run = tmp_path / "walker3-fixed-map-elites-retrain-modular" / "seed1"
    config = json.loads((run / "config.json").read_text())
    assert config["algorithm"] == "afpo" and config["source_controller"] == "fixed"
    assert config["group"] == "modular retrained on fixed (map-elites) bodies"


@pytest.mark.parametrize("args", [
    ["evolve", "--env", "walker", "--size", "3", "--controller", "fixed", "--algorithm", "nsga", *TINY],
    ["grid", "--settings", "W5", "--algorithms", "afpo,nsga", "--seeds", "1"],
    ["evolve", "--env", "walker", "--size", "3", "--controller", "fixed", "--algorithm", "ga", "--arch", "cpu",
     "--population", "2"],
])
def test_bad_algorithm_is_one_line_and_writes_nothing(tmp_path, args):
    out = tmp_path / "out"
    res = invoke(args + ["--out", str(out)])
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ")
    assert "nsga" in lines[0] or "population must be >= 3" in lines[0]
    assert not out.exists()


def test_help_names_every_algorithm():
    assert all(a in ALGORITHM_HELP for a in ALGORITHM_NAMES)
