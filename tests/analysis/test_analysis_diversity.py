"""The diversity-over-time figure: curves with bootstrap CIs per controller from the history's
diversity columns; skipped with a note for runs written before diversity tracking."""
import numpy as np
import pandas as pd
import pytest

from taichi_vox.analysis import FigureSkipped, fig_diversity_over_time, load_runs, make_all_figures
from taichi_vox.evo.storage import DIVERSITY_COLUMNS

from analysis_fakes import write_run

METRICS = ["best_so_far", *DIVERSITY_COLUMNS]


def constant(G, **values):
    """Diversity columns constant over G generations (defaults 0: one body, age 0)."""
    return {c: np.full(G, float(values.get(c, 0.0))) for c in DIVERSITY_COLUMNS}


def curves_of(out):
    return pd.read_csv(out / "diversity_over_time_curves.csv")


def test_drawn_from_synthetic_runs(synthetic_data, tmp_path):
    rows = fig_diversity_over_time(synthetic_data, tmp_path, n_boot=200)
    for ext in ("png", "pdf"):
        assert (tmp_path / f"diversity_over_time.{ext}").stat().st_size > 1000
    c = curves_of(tmp_path)
    assert set(c["metric"]) == set(METRICS)
    assert set(c["setting"]) == {"W5", "B7"} and set(c["group"]) == {"fixed", "modular"}
    assert (c["low"] <= c["mean"] + 1e-12).all() and (c["mean"] <= c["high"] + 1e-12).all()
    assert (c["n_runs"] == 6).all() and len(c) == len(METRICS) * 2 * 2 * 41
    # the synthetic fixed populations collapse sooner (time scale G/8 vs G/2)
    h = c[(c.metric == "mean_hamming") & (c.generation == 10)].set_index(["setting", "group"])["mean"]
    assert (h.xs("fixed", level="group") < h.xs("modular", level="group")).all()
    stats = {r["statistic"] for r in rows}
    assert stats == {f"final_mean_{m}" for m in METRICS}


def test_known_means_and_cis(tmp_path):
    """Three fixed runs at Hamming 0.2, 0.4, 0.6 -> mean 0.4 with a CI inside [0.2, 0.6]; two
    modular runs of identical bodies -> 0 with a zero-width CI; 1 distinct body."""
    for seed, ham in zip((1, 2, 3), (0.2, 0.4, 0.6)):
        write_run(tmp_path / "runs" / f"f{seed}", controller="fixed", seed=seed,
                  diversity=constant(5, mean_hamming=ham, distinct_bodies=4, material_entropy=ham))
    for seed in (1, 2):
        write_run(tmp_path / "runs" / f"m{seed}", controller="modular", seed=seed,
                  diversity=constant(5, distinct_bodies=1))
    fig_diversity_over_time(load_runs(tmp_path / "runs"), tmp_path / "out", n_boot=200)
    c = curves_of(tmp_path / "out").set_index(["metric", "group", "generation"]).sort_index()
    f = c.loc[("mean_hamming", "fixed")]
    assert np.allclose(f["mean"], 0.4) and (f["low"] >= 0.2 - 1e-12).all() and (f["high"] <= 0.6 + 1e-12).all()
    assert (f["low"] < 0.4).all() and (f["high"] > 0.4).all() and (f["n_runs"] == 3).all()
    m = c.loc[("mean_hamming", "modular")]
    assert (m[["mean", "low", "high"]] == 0).all().all()
    assert (c.loc[("distinct_bodies", "modular")]["mean"] == 1).all()
    assert (c.loc[("distinct_bodies", "fixed")]["mean"] == 4).all()


def test_skipped_with_a_note_without_the_columns(tmp_path):
    for seed in (1, 2):
        write_run(tmp_path / "runs" / f"f{seed}", controller="fixed", seed=seed, diversity=False)
    data = load_runs(tmp_path / "runs")
    assert data.history[list(DIVERSITY_COLUMNS)].isna().all().all()  # read back as "not recorded"
    with pytest.raises(FigureSkipped, match="no run records diversity.*before diversity tracking"):
        fig_diversity_over_time(data, tmp_path / "out")
    out = make_all_figures(data, tmp_path / "all", n_boot=20)
    assert "no run records diversity" in out["skipped"]["diversity_over_time"]
    assert "fitness_over_time" in out["files"]
    assert not (tmp_path / "all" / "diversity_over_time.png").exists()


def test_runs_resumed_from_before_the_columns(tmp_path):
    """A fixed run resumed at generation 2 from before diversity tracking (NaN rows 0..2) joins a
    complete one from generation 3 on; a modular group of old runs only is left out."""
    old = constant(6, mean_hamming=0.3)
    old["mean_hamming"][:3] = np.nan
    for c in DIVERSITY_COLUMNS:
        old[c][:3] = np.nan
    best = (5.0, 5.5, 6.0, 6.0, 7.0, 7.5)
    write_run(tmp_path / "runs" / "resumed", controller="fixed", seed=1, best=best, diversity=old)
    write_run(tmp_path / "runs" / "new", controller="fixed", seed=2, best=best,
              diversity=constant(6, mean_hamming=0.5))
    write_run(tmp_path / "runs" / "m", controller="modular", seed=1, best=best, diversity=False)
    fig_diversity_over_time(load_runs(tmp_path / "runs"), tmp_path / "out", n_boot=50)
    c = curves_of(tmp_path / "out")
    assert set(c["group"]) == {"fixed"}
    ham = c[c.metric == "mean_hamming"]
    assert ham["generation"].tolist() == [3, 4, 5] and np.allclose(ham["mean"], 0.4)
    assert (ham["n_runs"] == 2).all()
    fit = c[c.metric == "best_so_far"]
    assert fit["generation"].tolist() == [3, 4, 5] and np.allclose(fit["mean"], [6.0, 7.0, 7.5])
