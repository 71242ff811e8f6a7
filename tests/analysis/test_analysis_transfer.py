"""The transfer matrix: source task x target task, median champion fitness with a bootstrap CI
per cell, one panel per controller; skipped with a note without transfer runs."""
import numpy as np
import pandas as pd
import pytest

from taichi_vox.analysis import FigureSkipped, fig_transfer_matrix, load_runs, make_all_figures
from taichi_vox.analysis.figures import TRANSFER_COLUMNS, has_transfer_runs, transfer_cells
from taichi_vox.analysis.stats import bootstrap_median_ci

from analysis_fakes import write_run

SRC, TGT = "Climber-v0", "Carrier-v0"
# final (best-so-far) fitness per seed: known medians 6.0 (source's own co-optimisation), 4.0
# (modular on the target), 3.0 (the global controller retrained on the target, a second panel);
# the same-task modular retrain (the modular panel's diagonal) has one seed at 100.0
OWN, TRANSFER, TRANSFER_FIXED = (5.0, 6.0, 7.5), (3.5, 4.0, 9.0), (2.0, 3.0, 3.5)


def _write_transfer_runs(root):
    for seed, (own, tr, trf) in enumerate(zip(OWN, TRANSFER, TRANSFER_FIXED), start=1):
        write_run(root / "Climber-v0-5-fixed" / f"seed{seed}", env=SRC, size=5, controller="fixed", seed=seed,
                  best=(1.0, own))
        for ctrl, v in (("modular", tr), ("global", trf)):
            write_run(root / f"Climber-v0-5-fixed-retrain-{ctrl}-on-{TGT}" / f"seed{seed}", env=TGT, size=5,
                      controller=ctrl, mode="retrain", seed=seed, best=(1.0, v),
                      extra_config={"source": "Climber-v0-5-fixed", "source_env": SRC,
                                    "source_controller": "fixed",
                                    "group": f"{ctrl} retrained on fixed bodies from {SRC}"})
    # a retrain in the bodies' own world is no transfer run: it is the modular panel's diagonal
    write_run(root / "Climber-v0-5-fixed-retrain-modular" / "seed1", env=SRC, size=5, controller="modular",
              mode="retrain", seed=1, best=(1.0, 100.0), extra_config={"source_controller": "fixed"})


def test_transfer_matrix_cells_and_files(tmp_path):
    _write_transfer_runs(tmp_path / "runs")
    data = load_runs(tmp_path / "runs")
    assert has_transfer_runs(data)
    rows = fig_transfer_matrix(data, tmp_path / "out", n_boot=200)
    for ext in ("png", "pdf"):
        f = tmp_path / "out" / f"transfer_matrix.{ext}"
        assert f.exists() and f.stat().st_size > 1000
    cells = pd.read_csv(tmp_path / "out" / "transfer_matrix.csv")
    assert list(cells.columns) == TRANSFER_COLUMNS
    got = {(r.panel, r.source, r.target): r for r in cells.itertuples()}
    src, tgt = f"{SRC}:5", f"{TGT}:5"
    # the global panel has no same-task global retrain, so no diagonal (never the co-optimisation's 6.0)
    assert set(got) == {("modular on fixed bodies", src, src), ("modular on fixed bodies", src, tgt),
                        ("global on fixed bodies", src, tgt)}
    diag = got[("modular on fixed bodies", src, src)]
    assert bool(diag.diagonal) and diag.kind == "retrained"
    assert diag.median == pytest.approx(100.0) and diag.n == 1  # the same-task retrain's own fitness
    for panel, expect in (("modular on fixed bodies", TRANSFER), ("global on fixed bodies", TRANSFER_FIXED)):
        off = got[(panel, src, tgt)]
        assert not bool(off.diagonal)
        assert off.median == pytest.approx(float(np.median(expect))) and off.n == 3
        assert off.low <= off.median <= off.high
        m, lo, hi = bootstrap_median_ci(expect, n_boot=200, seed=0)
        assert (off.low, off.high) == pytest.approx((lo, hi))
    assert got[("modular on fixed bodies", src, tgt)].median == pytest.approx(4.0)
    assert got[("global on fixed bodies", src, tgt)].median == pytest.approx(3.0)
    assert {r["statistic"] for r in rows} == {"median_final_fitness"} and len(rows) == 3


def test_transfer_matrix_in_make_all_figures(tmp_path):
    _write_transfer_runs(tmp_path / "runs")
    out = make_all_figures(tmp_path / "runs", tmp_path / "out", n_boot=50)
    assert "transfer_matrix" in out["files"] and "transfer_matrix" not in out["skipped"]
    s = pd.read_csv(out["summary"])
    assert (s["figure"] == "transfer_matrix").sum() == 3


def test_transfer_matrix_skipped_without_transfer_runs(synthetic_data, tmp_path):
    assert not has_transfer_runs(synthetic_data)
    assert transfer_cells(synthetic_data).empty
    with pytest.raises(FigureSkipped, match="no transfer runs"):
        fig_transfer_matrix(synthetic_data, tmp_path)
    out = make_all_figures(synthetic_data, tmp_path / "o", figures=["transfer_matrix"], n_boot=20)
    assert "no transfer runs" in out["skipped"]["transfer_matrix"] and not out["files"]
    assert not (tmp_path / "o" / "transfer_matrix.png").exists()
    assert not (tmp_path / "o" / "transfer_matrix.csv").exists()


def test_bootstrap_median_ci():
    assert bootstrap_median_ci([2.0]) == (2.0, 2.0, 2.0)
    assert all(np.isnan(bootstrap_median_ci([])))
    m, lo, hi = bootstrap_median_ci([1.0, 2.0, 3.0, 10.0, np.nan], n_boot=500, seed=1)
    assert m == 2.5 and 1.0 <= lo <= m <= hi <= 10.0
    assert bootstrap_median_ci([1.0, 2.0, 3.0], seed=3) == bootstrap_median_ci([1.0, 2.0, 3.0], seed=3)
