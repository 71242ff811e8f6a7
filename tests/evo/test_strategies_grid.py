"""`GridPlan.algorithms`: one more grid axis; AFPO-only plans are stored as before it existed."""
import pytest

from taichi_vox.evo.grid import GridPlan

BASE = dict(settings=("W5",), controllers=("fixed", "modular"), seeds=(1, 2), generations=2,
            retrain_generations=2, population=3, steps=20)


def test_algorithms_axis():
    plan = GridPlan(**BASE, algorithms=("afpo", "map-elites"))
    assert [c.experiment for c in plan.coopt_configs()] == [
        "walker5-fixed", "walker5-modular", "walker5-fixed-map-elites", "walker5-modular-map-elites"]
    assert plan.comparable()["algorithms"] == ["afpo", "map-elites"]


def test_afpo_only_plan_is_stored_as_before():
    plan = GridPlan(**BASE)
    assert plan.algorithms == ("afpo",) and "algorithms" not in plan.comparable()
    assert [c.experiment for c in plan.coopt_configs()] == ["walker5-fixed", "walker5-modular"]


@pytest.mark.parametrize("algorithms, msg", [
    (("afpo", "nsga"), "unknown algorithm 'nsga'"),
    (("ga", "ga"), "distinct"),
    ((), "distinct"),
])
def test_bad_algorithms(algorithms, msg):
    with pytest.raises(ValueError, match=msg):
        GridPlan(**BASE, algorithms=algorithms)


def test_ga_group_needs_population_3():
    with pytest.raises(ValueError, match="population must be >= 3"):
        GridPlan(**{**BASE, "population": 2}, algorithms=("ga",))


@pytest.mark.slow
def test_grid_with_two_algorithms(tmp_path):
    from taichi_vox.analysis.grid_outputs import grid_figures_and_report
    from taichi_vox.evo.grid import GridState, run_grid

    plan = GridPlan(settings=("W3",), controllers=("fixed", "modular"), seeds=(1,), generations=2,
                    retrain_generations=1, population=3, steps=10, arch="cpu", checkpoint_every=1,
                    algorithms=("afpo", "map-elites"))
    out = tmp_path / "grid"
    run_grid(plan, out, report=grid_figures_and_report)
    tasks = GridState(out, plan).tasks
    assert all(t.state == "done" for t in tasks.values())
    assert sorted(k for k in tasks if k.startswith("coopt/")) == [
        "coopt/walker3-fixed", "coopt/walker3-fixed-map-elites", "coopt/walker3-modular",
        "coopt/walker3-modular-map-elites"]
    assert (out / "retrain" / "walker3-fixed-map-elites-retrain-modular" / "seed1" / "champion.json").exists()
    import pandas as pd
    fom = pd.read_csv(out / "evaluate" / "fixed-on-modular.csv")
    assert len(fom) == 1  # AFPO's modular champion only
    report = (out / "report.md").read_text()
    assert "## Search strategies" in report and "| W3 | modular | map-elites | 1 |" in report
    assert (out / "figures" / "archive_heatmap.png").stat().st_size > 0
