"""A grid written by taichi_vox 0.1.0 before the RunDir change still loads, resumes and draws.

tests/data/grid_v0_1_0 is the output of (at commit 7bb53cf, figures/ left out to keep it small)::

    tvox grid --settings W5 --controllers fixed,modular --seeds 1-2 --generations 2 \
        --retrain-generations 2 --population 1 --steps 20 --arch cpu --checkpoint-every 1

and tests/data/grid_v0_1_0_expected_gen3.csv the histories of the same co-optimisation runs
made straight to generation 3 by `tvox evolve` at that commit: resuming the stored runs from
their generation-2 checkpoints must give exactly those rows.
"""
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from taichi_vox.analysis import load_runs, make_all_figures
from taichi_vox.analysis.report import write_report
from taichi_vox.evo import EvolutionConfig, RunDir, default_run_dirs, run_evolution
from taichi_vox.evo.champions import load_champions, retrain_plans
from taichi_vox.evo.grid import GridPlan, GridState, run_grid

pytestmark = pytest.mark.slow

DATA = Path(__file__).resolve().parent.parent / "data"
PLAN = dict(settings=("W5",), controllers=("fixed", "modular"), seeds=(1, 2), generations=2,
            retrain_generations=2, population=1, steps=20, arch="cpu", precision="f64", checkpoint_every=1)
RUN = dict(population=1, steps=20, arch="cpu", precision="f64", checkpoint_every=1)


@pytest.fixture
def grid(tmp_path):
    out = tmp_path / "grid"
    shutil.copytree(DATA / "grid_v0_1_0", out)
    return out


def test_stored_grid_loads(grid):
    data = load_runs(grid, strict=True)
    assert len(data.runs) == 8 and set(data.runs["setting"]) == {"W5"}
    assert sorted(data.runs["group"].unique()) == [
        "fixed", "modular", "modular retrained on fixed bodies", "modular retrained on modular bodies"]
    assert (data.history.groupby("run").size() == 3).all()  # generations 0..2
    champs = load_champions([grid / "coopt"])
    assert [(c.experiment, c.seed) for c in champs] == [
        ("walker5-fixed", 1), ("walker5-fixed", 2), ("walker5-modular", 1), ("walker5-modular", 2)]
    assert {c.weights.shape for c in champs if c.controller == "modular"} == {(2401,)}
    for d in RunDir.below(grid, RunDir.HISTORY):
        assert d.load_checkpoint().generation == 2


def test_stored_grid_is_finished_and_resumes(grid):
    """The same plan finds nothing to do; longer runs continue from the stored checkpoints."""
    mtimes = {p: p.stat().st_mtime_ns for p in grid.rglob("*") if p.is_file() and p.name != "grid.json"}
    state = run_grid(GridPlan(**PLAN), grid)
    assert all(t.state == "done" for t in GridState(grid, GridPlan(**PLAN)).tasks.values())
    assert state.counts() == {"coopt": (2, 2), "retrain": (2, 2), "evaluate": (1, 1), "figures": (1, 1)}
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes

    # retraining on the stored fixed champions: generation 2 -> 3
    before = RunDir(grid / "retrain" / "walker5-fixed-retrain-modular" / "seed1").read_history()
    (cfg, dirs, bodies), = retrain_plans(load_champions([grid / "coopt" / "walker5-fixed"]), grid / "retrain",
                                         3, **RUN)
    results = run_evolution(cfg, dirs, bodies=bodies)
    assert [r.generation for r in results] == [3, 3]
    after = RunDir(dirs[0]).read_history()
    pd.testing.assert_frame_equal(after.iloc[:3], before)

    # co-optimisation: generation 2 -> 3 gives what a straight 3-generation run gave at 0.1.0
    expected = pd.read_csv(DATA / "grid_v0_1_0_expected_gen3.csv")
    for controller in ("fixed", "modular"):
        c = EvolutionConfig(env="walker", size=5, controller=controller, generations=3, seeds=(1, 2), **RUN)
        for r in run_evolution(c, default_run_dirs(grid / "coopt", c)):
            got = RunDir(r.run_dir).read_history().drop(columns="wall_time")
            # diversity is recorded from the first generation made after resuming (3), not before
            assert got["mean_hamming"].isna().tolist() == [True, True, True, False]
            assert got["distinct_bodies"].iloc[3] == 1  # population 1
            want = expected[(expected.experiment == c.experiment) & (expected.seed == r.seed)]
            want = want.drop(columns=["experiment", "seed"]).reset_index(drop=True)
            assert got["generation"].tolist() == [0, 1, 2, 3]
            np.testing.assert_allclose(got["best_fitness"], want["best_fitness"], rtol=0, atol=1e-12)
            np.testing.assert_allclose(got["median_fitness"], want["median_fitness"], rtol=0, atol=1e-12)
            for col in ("best_age", "best_id", "evaluations"):
                assert got[col].tolist() == want[col].tolist(), col


def test_stored_grid_draws_its_figures(grid, tmp_path):
    out = make_all_figures([grid / "coopt", grid / "retrain"], grid / "figures", n_boot=50)
    # 2 seeds x 3 generations: may be flat; written before diversity tracking: no diversity columns
    assert set(out["skipped"]) <= {"generations_to_85", "diversity_over_time"}
    assert "before diversity tracking" in out["skipped"]["diversity_over_time"]
    for files in out["files"].values():
        assert all(f.stat().st_size > 0 for f in files)
    report = write_report(grid, grid / "figures").read_text()
    assert "| W5 |" in report and "fixed on modular champions" in report
