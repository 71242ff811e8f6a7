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


# ---------------------------------------------------------------- when bodies collapse (report.md)
from taichi_vox.analysis import stats as S  # noqa: E402
from taichi_vox.analysis.report import diversity_table, write_report  # noqa: E402


def hamming_run(root, name, controller, seed, curve, **kw):
    curve = np.asarray(curve, dtype=float)
    div = constant(len(curve), distinct_bodies=kw.pop("distinct", 3), material_entropy=0.5)
    div["mean_hamming"] = curve
    return write_run(root / name, controller=controller, seed=seed, best=np.linspace(5, 6, len(curve)),
                     diversity=div, **kw)


def test_collapse_generation_on_hand_made_curves(tmp_path):
    hamming_run(tmp_path, "a", "fixed", 1, [0.4, 0.3, 0.2, 0.1, 0.1])      # half (0.2) at generation 2
    hamming_run(tmp_path, "b", "fixed", 2, [0.4, 0.39, 0.38, 0.3, 0.25])   # never
    hamming_run(tmp_path, "c", "modular", 1, [0.0, 0.0, 0.0, 0.0, 0.0])    # identical bodies: no collapse to find
    old = [np.nan, np.nan, 0.6, 0.2, 0.2]                                   # resumed from before tracking
    hamming_run(tmp_path, "d", "modular", 2, old)
    c = S.diversity_collapse(load_runs(tmp_path).history).set_index(["group", "seed"])
    assert c.loc[("fixed", 1), "collapse_generation"] == 2 and c.loc[("fixed", 1), "initial"] == 0.4
    assert np.isnan(c.loc[("fixed", 2), "collapse_generation"]) and c.loc[("fixed", 2), "collapse_rank_value"] == 5
    assert c.loc[("fixed", 2), "final"] == 0.25 and c.loc[("fixed", 2), "last_generation"] == 4
    assert np.isnan(c.loc[("modular", 1), "collapse_generation"])
    assert c.loc[("modular", 2), "initial"] == 0.6 and c.loc[("modular", 2), "collapse_generation"] == 3
    with pytest.raises(ValueError, match="fraction"):
        S.diversity_collapse(load_runs(tmp_path).history, fraction=1.5)


def test_report_says_when_bodies_collapse(tmp_path):
    """Fixed populations halve their Hamming distance at generation 2, modular ones never:
    collapse medians 2 and '-', 3/3 vs 0/3, and the rank-sum P of collapse generations is the
    one of 3 runs all ranked before 3 others."""
    grid = tmp_path / "grid"
    for seed in (1, 2, 3):
        hamming_run(grid / "coopt", f"f{seed}", "fixed", seed, [0.4, 0.3, 0.2, 0.1, 0.05 * seed], distinct=2)
        hamming_run(grid / "coopt", f"m{seed}", "modular", seed, [0.4, 0.38, 0.36, 0.34, 0.3 + 0.01 * seed])
    t = diversity_table(load_runs(grid)).set_index("group")
    assert t.loc["fixed", "n_collapsed"] == 3 and t.loc["fixed", "collapse_median"] == 2
    assert t.loc["modular", "n_collapsed"] == 0 and np.isnan(t.loc["modular", "collapse_median"])
    assert np.isclose(t.loc["fixed", "hamming_final"], 0.1) and np.isclose(t.loc["modular", "hamming_final"], 0.32)
    assert t.loc["fixed", "distinct_final"] == 2
    want = S.ranksum_test([2, 2, 2], [5, 5, 5])[1]
    assert np.isclose(t.loc["fixed", "p_collapse_fixed_vs_modular"], want) and want < 0.1
    text = write_report(grid).read_text()
    assert "## Morphological diversity" in text
    assert "| W3 | fixed | 3 | 0.400 → 0.100 | 2.0 | 0.500 | 3/3 | 2 |" in text
    assert "| W3 | modular | 3 | 0.400 → 0.320 |" in text and "| 0/3 | – |" in text


def test_report_without_diversity_has_no_such_section(tmp_path):
    for seed in (1, 2):
        write_run(tmp_path / "grid" / "coopt" / f"f{seed}", controller="fixed", seed=seed, diversity=False)
    assert diversity_table(load_runs(tmp_path / "grid")).empty
    assert "Morphological diversity" not in write_report(tmp_path / "grid").read_text()
