"""Every figure is written (PNG + PDF, non-empty) and summary.csv has the plotted numbers."""
import pandas as pd
import pytest

from taichi_vox.analysis import FigureSkipped, fig_retrain, load_runs, make_all_figures
from taichi_vox.analysis.figures import FIGURE_NAMES, SUMMARY_COLUMNS

from analysis_fakes import write_run


def test_make_all_figures(synthetic_data, tmp_path):
    out = make_all_figures(synthetic_data, tmp_path / "figs", n_boot=200)
    assert out["skipped"] == {}
    assert set(out["files"]) == set(FIGURE_NAMES) - {"transfer_matrix"}  # no transfer runs: not drawn
    for name, files in out["files"].items():
        assert [f.suffix for f in files] == [".png", ".pdf"]
        for f in files:
            assert f.exists() and f.stat().st_size > 1000, f
    assert (tmp_path / "figs" / "fitness_over_time_curves.csv").exists()
    runs = pd.read_csv(out["runs"])
    assert len(runs) == len(synthetic_data.runs)
    assert {"setting", "group", "seed", "final_fitness", "champion_body", "generation_to_85"} <= set(runs.columns)
    s = pd.read_csv(out["summary"])
    assert list(s.columns[: len(SUMMARY_COLUMNS)]) == SUMMARY_COLUMNS
    assert set(s["figure"]) == set(FIGURE_NAMES) - {"transfer_matrix"}
    tests = s[s["statistic"] == "ranksums_statistic"]
    assert tests["p_value"].between(0, 1).all() and tests["mark"].isin(["***", "**", "*", "ns"]).all()
    ff = tests[(tests["figure"] == "final_fitness") & (tests["setting"] == "W5")]
    assert len(ff) == 1 and ff["p_value"].iloc[0] < 0.05  # synthetic fixed >> modular
    rt = s[(s["figure"] == "retrain") & (s["statistic"] == "mean_final_fitness")]
    assert set(rt["group"]) == {"modular", "modular retrained on modular bodies",
                                "modular retrained on fixed bodies", "fixed",
                                "fixed controller on modular bodies"}
    curve = s[(s["figure"] == "fitness_over_time")]
    assert (curve["low"] <= curve["value"]).all() and (curve["value"] <= curve["high"]).all()
    tsne = s[(s["figure"] == "tsne") & (s["statistic"] == "mean_intra_cluster_distance")]
    assert len(tsne) == 4


def test_make_all_figures_from_paths_and_skip_retrain(tmp_path):
    for seed in (1, 2, 3):
        write_run(tmp_path / "runs" / f"f{seed}", controller="fixed", seed=seed, best=(5, 6 + seed, 8 + seed))
        write_run(tmp_path / "runs" / f"m{seed}", controller="modular", seed=seed, best=(5, 5.5, 6 + seed / 10))
    out = make_all_figures([tmp_path / "runs"], tmp_path / "out", n_boot=50)
    assert "retrain" in out["skipped"] and "no retrain runs" in out["skipped"]["retrain"]
    assert set(out["files"]) == set(FIGURE_NAMES) - {"retrain", "transfer_matrix"}
    assert out["n_runs"] == 6
    assert not (tmp_path / "out" / "retrain.png").exists()
    s = pd.read_csv(tmp_path / "out" / "summary.csv")
    assert "retrain" not in set(s["figure"])
    with pytest.raises(FigureSkipped, match="no retrain runs"):
        fig_retrain(load_runs(tmp_path / "runs"), tmp_path / "out")
    with pytest.raises(ValueError, match="unknown figure"):
        make_all_figures(tmp_path / "runs", tmp_path / "out", figures=["nope"])


def test_make_all_figures_only_retrain_runs(tmp_path):
    import numpy as np

    body = np.array([[0, 0, 0], [4, 0, 4], [3, 3, 3]])
    write_run(tmp_path / "r1", controller="modular", mode="retrain", frozen=body,
              extra_config={"source_controller": "fixed"})
    out = make_all_figures(tmp_path, tmp_path / "o", n_boot=20)
    for name in ("fitness_over_time", "final_fitness", "generations_to_85", "tsne", "champion_bodies"):
        assert name in out["skipped"]
    assert "retrain" in out["files"]
    assert (tmp_path / "o" / "summary.csv").exists()


def test_no_runs_raises(tmp_path):
    with pytest.raises(ValueError, match="no run directories"):
        make_all_figures(tmp_path, tmp_path / "o")
