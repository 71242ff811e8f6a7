"""The transfer matrix from evaluate-*-on-OTHER.csv tables (`tvox evaluate --from-champions RUNS
--env OTHER`): champion bodies scored once in another task, next to the retrain transfers."""
import warnings

import numpy as np
import pandas as pd
import pytest

from taichi_vox.analysis import fig_transfer_matrix, load_runs, make_all_figures
from taichi_vox.analysis.figures import TRANSFER_COLUMNS, has_transfer_data, has_transfer_runs, transfer_cells
from taichi_vox.analysis.runs import (TRANSFER_EVALUATION_COLUMNS, TransferTableError,
                                      discover_transfer_evaluations)
from taichi_vox.analysis.stats import bootstrap_median_ci

from analysis_fakes import write_run

SRC, TGT = "Climber-v0", "Carrier-v0"
S_SRC, S_TGT = f"{SRC}:5", f"{TGT}:5"
SEEDS = (1, 2, 3)
OWN_FIXED, OWN_MODULAR = (5.0, 6.0, 7.5), (2.0, 8.0, 8.5)  # co-opt final fitness: medians 6.0, 8.0
# fitness in the target task per seed: fixed on fixed bodies (median 4.0), fixed on modular bodies
# (median 1.5), modular (own weights) on modular bodies: one NaN score (median 1.5 of two)
FIXED_ON_FIXED, FIXED_ON_MODULAR, MODULAR_ON_MODULAR = (2.0, 4.0, 9.0), (1.0, 1.5, 3.0), (0.5, 2.5, np.nan)
TABLE = ["setting", "env", "size", "run_controller", "seed", "run_dir", "evolved_fitness", "controller",
         "fitness", "target_env"]


def _rows(root, run_controller, controller, scores, own, target=TGT, env=SRC):
    return [dict(setting=f"{env}:5", env=env, size=5, run_controller=run_controller, seed=s,
                 run_dir=str(root / f"{env}-5-{run_controller}" / f"seed{s}"), evolved_fitness=o,
                 controller=controller, fitness=f, target_env=target)
            for s, f, o in zip(SEEDS, scores, own)]


def _write_coopt(root):
    for seed, f, m in zip(SEEDS, OWN_FIXED, OWN_MODULAR):
        write_run(root / f"{SRC}-5-fixed" / f"seed{seed}", env=SRC, size=5, controller="fixed", seed=seed,
                  best=(1.0, f))
        write_run(root / f"{SRC}-5-modular" / f"seed{seed}", env=SRC, size=5, controller="modular", seed=seed,
                  best=(1.0, m))


def _write_scored(root):
    """Co-opt runs under root and, as `tvox evaluate ... --env Carrier-v0` writes them at
    FIRST_SOURCE, the tables; plus tables that are no transfer (ignored)."""
    _write_coopt(root)
    fixed = _rows(root, "fixed", "fixed", FIXED_ON_FIXED, OWN_FIXED) + \
        _rows(root, "modular", "fixed", FIXED_ON_MODULAR, OWN_MODULAR)
    # a champion of the target task itself scored there: no transfer, dropped
    fixed += _rows(root, "fixed", "fixed", (100.0,), (100.0,), env=TGT)
    pd.DataFrame(fixed, columns=TABLE).to_csv(root / f"evaluate-fixed-on-{TGT}.csv", index=False)
    modular = _rows(root, "modular", "modular", MODULAR_ON_MODULAR, OWN_MODULAR)
    (root / "exp").mkdir()  # a table lower down (another source directory)
    pd.DataFrame(modular, columns=TABLE).to_csv(root / "exp" / f"evaluate-modular-on-{TGT}.csv", index=False)
    # without target_env: `tvox evaluate` without --env, and the grid's table -- not transfers
    plain = pd.DataFrame(_rows(root, "modular", "fixed", (50.0,) * 3, OWN_MODULAR), columns=TABLE[:-1])
    plain.to_csv(root / "evaluate-fixed.csv", index=False)
    (root / "evaluate").mkdir()
    plain.to_csv(root / "evaluate" / "fixed-on-modular.csv", index=False)


def _cells_by_key(cells):
    return {(r.panel, r.source, r.target): r for r in cells.itertuples()}


def test_scored_cells_match_hand_computed_medians(tmp_path):
    root = tmp_path / "runs"
    _write_scored(root)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # the tables without target_env: no warning either
        data = load_runs(root)
    ev = data.transfer_evaluations
    assert list(ev.columns) == TRANSFER_EVALUATION_COLUMNS
    assert len(ev) == 9 and set(ev["target_setting"]) == {S_TGT} and set(ev["setting"]) == {S_SRC}
    assert 50.0 not in set(ev["fitness"]) and 100.0 not in set(ev["fitness"])
    assert has_transfer_data(data) and has_transfer_runs(data)

    cells = transfer_cells(data, n_boot=200)
    assert list(cells.columns) == TRANSFER_COLUMNS and set(cells["kind"]) == {"scored"}
    got = _cells_by_key(cells)
    assert set(got) == {
        ("fixed scored on fixed bodies", S_SRC, S_SRC), ("fixed scored on fixed bodies", S_SRC, S_TGT),
        ("fixed scored on modular bodies", S_SRC, S_TGT),  # no diagonal: fixed controller != modular
        ("modular scored on modular bodies", S_SRC, S_SRC), ("modular scored on modular bodies", S_SRC, S_TGT),
    }
    for panel, scores, n in (("fixed scored on fixed bodies", FIXED_ON_FIXED, 3),
                             ("fixed scored on modular bodies", FIXED_ON_MODULAR, 3),
                             ("modular scored on modular bodies", MODULAR_ON_MODULAR, 2)):
        c = got[(panel, S_SRC, S_TGT)]
        assert c.median == pytest.approx(float(np.nanmedian(scores))) and c.n == n and not c.diagonal
        _, lo, hi = bootstrap_median_ci(scores, n_boot=200, seed=0)
        assert (c.low, c.high) == pytest.approx((lo, hi))
    assert got[("fixed scored on fixed bodies", S_SRC, S_TGT)].median == pytest.approx(4.0)
    assert got[("fixed scored on modular bodies", S_SRC, S_TGT)].median == pytest.approx(1.5)
    assert got[("modular scored on modular bodies", S_SRC, S_TGT)].median == pytest.approx(1.5)
    for panel, own in (("fixed scored on fixed bodies", 6.0), ("modular scored on modular bodies", 8.0)):
        d = got[(panel, S_SRC, S_SRC)]  # the source co-opt runs' own champions
        assert d.diagonal and d.median == pytest.approx(own) and d.n == 3
    c = got[("fixed scored on fixed bodies", S_SRC, S_TGT)]
    assert (c.controller, c.source_controller) == ("fixed", "fixed")
    assert got[("fixed scored on modular bodies", S_SRC, S_TGT)].source_controller == "modular"


def test_figure_drawn_with_only_scored_transfers(tmp_path):
    root = tmp_path / "runs"
    _write_scored(root)
    out = make_all_figures(root, tmp_path / "out", n_boot=50)  # the default set: no transfer run loaded
    assert "transfer_matrix" in out["files"] and "transfer_matrix" not in out["skipped"]
    for ext in ("png", "pdf"):
        f = tmp_path / "out" / f"transfer_matrix.{ext}"
        assert f.exists() and f.stat().st_size > 1000
    cells = pd.read_csv(tmp_path / "out" / "transfer_matrix.csv")
    assert list(cells.columns) == TRANSFER_COLUMNS and len(cells) == 5 and set(cells["kind"]) == {"scored"}
    s = pd.read_csv(out["summary"])
    s = s[s["figure"] == "transfer_matrix"]
    assert len(s) == 5
    assert set(s.loc[s["diagonal"].astype(bool), "statistic"]) == {"median_final_fitness"}
    assert set(s.loc[~s["diagonal"].astype(bool), "statistic"]) == {"median_scored_fitness"}


def test_scored_and_retrained_panels_side_by_side(tmp_path):
    root = tmp_path / "runs"
    _write_scored(root)
    for seed, v in zip(SEEDS, (3.5, 4.0, 9.0)):
        write_run(root / f"{SRC}-5-modular-retrain-fixed-on-{TGT}" / f"seed{seed}", env=TGT, size=5,
                  controller="modular", mode="retrain", seed=seed, best=(1.0, v),
                  extra_config={"source_env": SRC, "source_controller": "fixed"})
    rows = fig_transfer_matrix(load_runs(root), tmp_path / "out", n_boot=50)
    cells = pd.read_csv(tmp_path / "out" / "transfer_matrix.csv")
    kinds = cells.groupby("panel")["kind"].first().to_dict()
    assert kinds == {"modular on fixed bodies": "retrained", "fixed scored on fixed bodies": "scored",
                     "fixed scored on modular bodies": "scored", "modular scored on modular bodies": "scored"}
    got = _cells_by_key(cells)
    assert got[("modular on fixed bodies", S_SRC, S_TGT)].median == pytest.approx(4.0)
    # no same-task modular retrain loaded: no diagonal in the retrained panel (not the fixed co-opt's 6.0)
    assert ("modular on fixed bodies", S_SRC, S_SRC) not in got
    assert len(rows) == len(cells) == 6


def test_same_table_through_two_paths_counts_once(tmp_path):
    root = tmp_path / "runs"
    _write_scored(root)
    table = root / "exp" / f"evaluate-modular-on-{TGT}.csv"
    assert discover_transfer_evaluations([root, root / "exp", table]) == sorted(
        [table.resolve(), (root / f"evaluate-fixed-on-{TGT}.csv").resolve()])
    once, twice = load_runs(root), load_runs([root, root / "exp", table, root])
    assert len(twice.transfer_evaluations) == len(once.transfer_evaluations) == 9
    c = _cells_by_key(transfer_cells(twice, n_boot=20))
    assert c[("modular scored on modular bodies", S_SRC, S_TGT)].n == 2
    assert c[("fixed scored on fixed bodies", S_SRC, S_TGT)].n == 3
    # subset() keeps the tables (they belong to no loaded run)
    assert len(twice.subset(twice.runs["controller"] == "fixed").transfer_evaluations) == 9


@pytest.mark.parametrize("content, reason", [
    ("", "unreadable"),
    ("a,b\n1,2\n", "missing column"),
    (",".join(TABLE) + f"\n{S_SRC},{SRC},five,fixed,1,x,5.0,fixed,2.0,{TGT}\n", "not a number"),
])
def test_damaged_table_skipped_with_a_warning(tmp_path, content, reason):
    root = tmp_path / "runs"
    _write_scored(root)
    bad = root / "more" / "evaluate-global-on-Thrower-v0.csv"
    bad.parent.mkdir()
    bad.write_text(content)
    with pytest.warns(UserWarning, match=bad.name) as record:
        data = load_runs(root)
    assert any(bad.name in str(w.message) and reason in str(w.message) for w in record)
    assert len(data.transfer_evaluations) == 9  # the good tables still loaded
    assert str(bad.resolve()) not in set(data.transfer_evaluations["file"])
    with pytest.raises(TransferTableError, match=bad.name):
        load_runs(root, strict=True)


def test_no_tables_no_scored_panels(synthetic_data, tmp_path):
    ev = synthetic_data.transfer_evaluations
    assert ev.empty and list(ev.columns) == TRANSFER_EVALUATION_COLUMNS
    assert not has_transfer_data(synthetic_data)
    # a table whose every row was scored in the bodies' own task: no transfer
    root = tmp_path / "runs"
    _write_coopt(root)
    pd.DataFrame(_rows(root, "fixed", "fixed", FIXED_ON_FIXED, OWN_FIXED, target=SRC), columns=TABLE) \
        .to_csv(root / f"evaluate-fixed-on-{SRC}.csv", index=False)
    data = load_runs(root)
    assert data.transfer_evaluations.empty and not has_transfer_data(data)
    assert transfer_cells(data).empty
