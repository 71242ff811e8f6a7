"""`tvox grid` end to end on a tiny budget: locally (killed and resumed) and on a local Ray."""
import json

import pytest

from taichi_vox.analysis.grid_outputs import grid_figures_and_report
from taichi_vox.evo.grid import GridPlan, GridState, run_grid
from taichi_vox.evo.settings import parse_setting

pytestmark = pytest.mark.slow

TINY = dict(settings=("W3", "B3"), controllers=("fixed", "modular"), seeds=(1, 2), generations=3,
            retrain_generations=2, steps=20, arch="cpu", checkpoint_every=1)


class Crash(RuntimeError):
    pass


def history_mtimes(out, stage):
    return {str(p): p.stat().st_mtime_ns for p in (out / stage).rglob("history.parquet")}


def check_finished(out, plan):
    state = GridState(out, plan)
    assert all(t.state == "done" for t in state.tasks.values())
    assert len(state.tasks) == 4 + 4 + 1 + 1
    report = (out / "report.md").read_text()
    assert "| W3 |" in report and "| B3 |" in report and "reproduced" in report
    for name in ("fitness_over_time.png", "final_fitness.pdf", "retrain.png", "summary.csv"):
        assert (out / "figures" / name).stat().st_size > 0
    assert (out / "evaluate" / "fixed-on-modular.csv").stat().st_size > 0
    assert len(list((out / "coopt").rglob("champion.json"))) == 8
    assert len(list((out / "retrain").rglob("champion.json"))) == 8


def test_grid_killed_midway_resumes_without_redoing_finished_work(tmp_path):
    plan = GridPlan(**TINY)
    out = tmp_path / "grid"
    done = []

    def crash_after_two(state):
        done.append(1)
        if len(done) == 2:
            raise Crash("simulated kill")

    with pytest.raises(Crash):
        run_grid(plan, out, report=grid_figures_and_report, progress=crash_after_two)
    stored = json.loads((out / "grid.json").read_text())
    finished = [k for k, t in stored["tasks"].items() if t["state"] == "done"]
    assert finished == ["coopt/walker3-fixed", "coopt/walker3-modular"]
    before = history_mtimes(out, "coopt")
    run_grid(plan, out, report=grid_figures_and_report)
    after = history_mtimes(out, "coopt")
    for path, mtime in before.items():
        if "walker3" in path:
            assert after[path] == mtime, f"{path} was rewritten"
    check_finished(out, plan)
    # a third run has nothing left to do
    again = run_grid(plan, out, report=grid_figures_and_report)
    assert history_mtimes(out, "coopt") == after
    assert all(t.state == "done" for t in again.tasks.values())


def test_grid_refuses_a_different_plan(tmp_path):
    out = tmp_path / "g"
    GridState(out, GridPlan(**TINY)).save()
    with pytest.raises(ValueError, match="different plan"):
        GridState(out, GridPlan(**{**TINY, "seeds": (1, 2, 3)}))


def test_settings_are_parsed_and_checked():
    assert parse_setting("w7") == ("walker", 7)
    assert parse_setting("B5") == ("bridge", 5)
    for bad in ("X5", "W", "W12", "B2"):
        with pytest.raises(ValueError):
            parse_setting(bad)


def test_grid_on_local_ray(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'taichi_vox[cluster]')")
    ray.init(address="local", num_cpus=2, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
    try:
        plan = GridPlan(**TINY)
        state = run_grid(plan, tmp_path / "grid", ray_address="local", max_parallel=2, report=grid_figures_and_report)
        assert all(t.state == "done" for t in state.tasks.values())
        check_finished(tmp_path / "grid", plan)
    finally:
        ray.shutdown()
