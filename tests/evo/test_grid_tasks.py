"""`tvox grid` on an EvoGym task setting ('Climber-v0:5') next to a paper setting, on a tiny
budget: plan (steps per setting), run all four stages, resume with nothing to do, and refuse bad
settings before anything is written."""
import json

import pytest
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.analysis.grid_outputs import grid_figures_and_report
from taichi_vox.analysis.runs import order_settings
from taichi_vox.evo.grid import GridPlan, GridState, run_grid
from taichi_vox.evo.settings import setting_label

TINY = dict(controllers=("fixed", "modular"), seeds=(1, 2), generations=1, retrain_generations=1,
            population=2, arch="cpu", checkpoint_every=1)


def invoke(args):
    return CliRunner().invoke(cli.main, args, catch_exceptions=False)


def test_task_settings_are_named_and_given_their_task_limit():
    plan = GridPlan(settings=("w5", "climber-v0:5", "Carrier-v0:5"), **TINY)
    assert plan.settings == ("W5", "Climber-v0:5", "Carrier-v0:5")
    assert plan.steps is None  # defaults differ: 500, 400, 500
    assert [(c.experiment, c.steps) for c in plan.coopt_configs()] == [
        ("walker5-fixed", 500), ("walker5-modular", 500), ("Climber-v0-5-fixed", 400),
        ("Climber-v0-5-modular", 400), ("Carrier-v0-5-fixed", 500), ("Carrier-v0-5-modular", 500)]
    assert plan.comparable()["steps_per_setting"] == {"W5": 500, "Climber-v0:5": 400, "Carrier-v0:5": 500}
    # one default for all settings is stored as a number; --steps overrides every setting
    assert GridPlan(settings=("Climber-v0:5",), **TINY).steps == 400
    forced = GridPlan(settings=("W5", "Climber-v0:5"), steps=20, **TINY)
    assert {c.steps for c in forced.coopt_configs()} == {20} and "steps_per_setting" not in forced.comparable()
    # the paper's plans are stored exactly as before (steps 500 whether given or not)
    assert GridPlan().comparable() == GridPlan(steps=500).comparable()
    assert GridPlan().comparable()["steps"] == 500 and "steps_per_setting" not in GridPlan().comparable()


def test_settings_are_labelled_and_ordered_from_the_registry():
    assert setting_label("W5") == "W5 (Walker-v0, 5×5)"
    assert setting_label("B7") == "B7 (BridgeWalker-v0, 7×7)"
    assert setting_label("Climber-v0:5") == "Climber-v0, 5×5"
    assert order_settings(["Climber-v0:5", "B5", "Carrier-v0:4", "W7", "W5", "Carrier-v0:3"]) == [
        "W5", "W7", "B5", "Carrier-v0:3", "Carrier-v0:4", "Climber-v0:5"]


@pytest.mark.parametrize("bad, words", [("Moon-v0:5", ["unknown task 'Moon-v0'", "Climber-v0"]),
                                        ("Climber-v0:9", ["size 9 does not fit Climber-v0", "3..5"]),
                                        ("W5,Climber-v0:x", ["task id, a colon, then the size"])])
def test_bad_task_settings_are_refused_before_anything_is_written(tmp_path, bad, words):
    out = tmp_path / "g"
    res = invoke(["grid", "--settings", bad, "--seeds", "1-2", "--generations", "1", "--out", str(out)])
    assert res.exit_code != 0
    msg = res.output.strip()
    assert len(msg.splitlines()) == 1, msg
    for w in words:
        assert w in msg, msg
    assert not out.exists()


@pytest.mark.slow
def test_tiny_task_grid_runs_resumes_and_reports(tmp_path):
    out = tmp_path / "grid"
    args = ["grid", "--settings", "Climber-v0:5", "--seeds", "1-2", "--generations", "1",
            "--retrain-generations", "1", "--population", "2", "--steps", "20", "--arch", "cpu",
            "--checkpoint-every", "1", "--out", str(out)]
    res = invoke(args)
    assert res.exit_code == 0, res.output
    plan = GridPlan(settings=("Climber-v0:5",), steps=20, **TINY)
    state = GridState(out, plan)
    assert sorted(state.tasks) == ["coopt/Climber-v0-5-fixed", "coopt/Climber-v0-5-modular",
                                   "evaluate/fixed-on-modular", "figures",
                                   "retrain/Climber-v0-5-fixed", "retrain/Climber-v0-5-modular"]
    assert all(t.state == "done" for t in state.tasks.values())
    for d in (out / "coopt").rglob("config.json"):
        cfg = json.loads(d.read_text())
        assert (cfg["env"], cfg["size"], cfg["steps"]) == ("Climber-v0", 5, 20)
    assert len(list((out / "retrain").rglob("champion.json"))) == 4
    assert {json.loads(p.read_text())["steps"] for p in (out / "retrain").rglob("config.json")} == {20}
    fom = (out / "evaluate" / "fixed-on-modular.csv").read_text()
    assert "Climber-v0:5" in fom and len(fom.strip().splitlines()) == 3  # header + 2 modular champions
    for name in ("fitness_over_time.png", "final_fitness.pdf", "retrain.png", "summary.csv", "runs.csv"):
        assert (out / "figures" / name).stat().st_size > 0
    # no file name written by the figures or the report holds the setting's ':'
    assert not [p for p in out.rglob("*") if ":" in p.name]
    report = (out / "report.md").read_text()
    assert "| Climber-v0:5 |" in report and "Climber-v0, 5×5" in report
    assert "the task's episode return" in report
    assert "The paper's claims on EvoGym tasks" in report and "the paper's thresholds" in report
    assert "## The paper's claims\n" not in report  # no paper setting: no reproduction table

    # resuming finds nothing to do: no run file is rewritten
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "grid.json"}
    res = invoke(args)
    assert res.exit_code == 0, res.output
    assert "coopt: 2/2 done" in res.output and "figures: 1/1 done" in res.output
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    # the same directory refuses a plan with other steps (here: the task's default, 400)
    res = invoke([a for a in args if a not in ("--steps", "20")])
    assert res.exit_code != 0 and "different plan" in res.output and "steps" in res.output


@pytest.mark.slow
def test_mixed_grid_report_keeps_the_paper_claims_for_the_paper_settings(tmp_path):
    plan = GridPlan(settings=("W3", "Climber-v0:3"), steps=20, **TINY)
    out = tmp_path / "grid"
    state = run_grid(plan, out, report=grid_figures_and_report)
    assert all(t.state == "done" for t in state.tasks.values())
    report = (out / "report.md").read_text()
    paper, _, tasks = report.partition("## The paper's claims on EvoGym tasks")
    tasks, _, diversity = tasks.partition("## Morphological diversity")
    assert "| W3 | fixed |" in diversity and "| Climber-v0:3 | modular |" in diversity
    claims = paper.split("## The paper's claims\n", 1)[1]
    assert "| W3 |" in claims and "Climber-v0:3" not in claims and "reproduced" in claims
    assert "| Climber-v0:3 |" in tasks and "| W3 |" not in tasks
    assert "- W3: W3 (Walker-v0, 3×3)" in report and "- Climber-v0:3: Climber-v0, 3×3" in report
