"""A task of one's own through the CLI: `--env-module FILE` registers the tutorial's weighted-sum
task (examples/evogym_tutorial/envs/simple_env_kernel.py, SimpleWalkerSteady-v0) for tvox
evolve, view and ppo; the run's config.json records the module and the task's definition, so
the same command resumes it and a changed definition is refused; a run whose task this process
does not know is named, not crashed on. (One kernel variant, shared with
tests/evogym_api/test_custom_reward.py.)"""
import json
from pathlib import Path

import pytest

from cli_helpers import invoke
from taichi_vox.evo.config import unregistered_task
from taichi_vox.evo.settings import experiment_name, setting_name

ROOT = Path(__file__).resolve().parents[2]
TUTORIAL = ROOT / "examples" / "evogym_tutorial"
EXAMPLE = TUTORIAL / "envs" / "simple_env_kernel.py"
TASK = "SimpleWalkerSteady-v0"
TINY = ["--size", "5", "--controller", "fixed", "--seeds", "1", "--population", "2", "--steps", "20", "--arch", "cpu"]


@pytest.fixture(scope="module", autouse=True)
def tutorial_imported():
    """The file as the other tutorial tests import it (package `envs`): --env-module of its path
    then finds its tasks registered instead of running it a second time."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(TUTORIAL))
        import envs.simple_env_kernel  # noqa: F401

        yield


def test_evolve_resume_view_and_ppo_of_a_registered_task(tmp_path):
    out = tmp_path / "runs"
    evolve = ["evolve", "--env-module", str(EXAMPLE), "--env", TASK, *TINY, "--out", str(out)]
    first = invoke([*evolve, "--generations", "1"])
    assert first.exit_code == 0, first.output
    run = out / f"{TASK}-5-fixed" / "seed1"
    config = json.loads((run / "config.json").read_text())
    assert config["env"] == TASK and config["env_module"] == str(EXAMPLE.resolve())
    assert [t["term"] for t in config["task"]["reward"]] == ["dx", "dy", "collapse"]
    assert [t["weight"] for t in config["task"]["reward"]] == [1.0, -0.2, 0.5]

    resumed = invoke([*evolve, "--generations", "2"])  # the same command, more generations: resumes
    assert resumed.exit_code == 0 and "generation 2" in resumed.output, resumed.output
    assert json.loads((run / "champion.json").read_text())["generation"] <= 2

    config["task"]["reward"][2]["weight"] = 0.7  # as if the file's task had changed since
    (run / "config.json").write_text(json.dumps(config))
    changed = invoke([*evolve, "--generations", "3"])
    assert changed.exit_code == 1 and "refusing to reuse" in changed.output and "task: stored" in changed.output
    assert len(changed.output.strip().splitlines()) == 1, changed.output
    config["task"]["reward"][2]["weight"] = 0.5
    (run / "config.json").write_text(json.dumps(config))

    page = invoke(["view", "--env-module", str(EXAMPLE), str(out), "--out", str(tmp_path / "page.html")])
    assert page.exit_code == 0, page.output
    html = (tmp_path / "page.html").read_text()
    assert TASK in html and "no replay" not in html

    body = tmp_path / "body.json"
    body.write_text(json.dumps([[3, 3, 3], [3, 3, 3], [3, 0, 3]]))
    ppo = invoke(["ppo", "--env-module", str(EXAMPLE), "--env", TASK, "--body", str(body), "--timesteps", "64",
                  "--envs-per-body", "2", "--arch", "cpu", "--out", str(tmp_path / "ppo")])
    assert ppo.exit_code == 0 and "eval return" in ppo.output, ppo.output
    assert json.loads((tmp_path / "ppo" / "config.json").read_text())["task"]["task_id"] == TASK


def test_an_unknown_task_id_and_a_bad_module_are_one_line(tmp_path):
    typo = invoke(["evolve", "--env-module", str(EXAMPLE), "--env", "SimpleWalkerSteedy-v0", *TINY,
                   "--generations", "1", "--out", str(tmp_path)])
    assert typo.exit_code == 2 and "did you mean SimpleWalkerSteady-v0" in typo.output
    missing = invoke(["evolve", "--env-module", str(tmp_path / "nope.py"), "--env", TASK, *TINY,
                      "--generations", "1", "--out", str(tmp_path)])
    assert missing.exit_code == 1 and "no such Python file" in missing.output
    empty = tmp_path / "empty_tasks.py"
    empty.write_text("X = 1\n")
    none = invoke(["ppo", "--env-module", str(empty), "--env", TASK, "--body", "b.json"])
    assert none.exit_code == 1 and "registers no task" in none.output
    broken = tmp_path / "broken_tasks.py"
    broken.write_text("raise RuntimeError('boom')\n")
    failed = invoke(["view", "--env-module", str(broken), str(tmp_path)])
    assert failed.exit_code == 1 and "importing it failed: RuntimeError: boom" in failed.output
    assert not list(tmp_path.glob("*/seed1"))


def test_a_run_of_a_task_this_process_does_not_know_keeps_its_names_and_says_what_to_give():
    config = {"env": "Nowhere-v3", "env_module": "/work/tasks.py"}
    assert unregistered_task(config) == ("Nowhere-v3 is a task of your own that this process has not registered: "
                                         "give --env-module /work/tasks.py")
    assert unregistered_task({"env": TASK}) is None and unregistered_task({"env": "walker"}) is None
    assert setting_name("Nowhere-v3", 5) == "Nowhere-v3:5"
    assert experiment_name("Nowhere-v3", 5, "fixed") == "Nowhere-v3-5-fixed"


GRID_TINY = ["--controllers", "fixed", "--seeds", "1", "--generations", "1", "--population", "2", "--steps", "20",
             "--arch", "cpu"]


def test_grid_of_a_registered_task_runs_every_stage_and_records_its_module(tmp_path):
    out = tmp_path / "grid"
    res = invoke(["grid", "--env-module", str(EXAMPLE), "--settings", f"{TASK}:5", *GRID_TINY, "--out", str(out)])
    assert res.exit_code == 0, res.output
    for stage in ("coopt", "retrain"):
        assert f"{stage}: 1/1 done" in res.output
    for run in (out / "coopt" / f"{TASK}-5-fixed" / "seed1", out / "retrain" / f"{TASK}-5-fixed-retrain-modular" / "seed1"):
        config = json.loads((run / "config.json").read_text())
        assert config["env"] == TASK and config["env_module"] == str(EXAMPLE.resolve()), run
    assert f"{TASK}:5" in (out / "report.md").read_text()
    again = invoke(["grid", "--env-module", str(EXAMPLE), "--settings", f"{TASK}:5", *GRID_TINY, "--out", str(out)])
    assert again.exit_code == 0 and "coopt: 1/1 done" in again.output, again.output  # finished: nothing redone


def test_grid_names_env_module_for_a_task_id_it_does_not_know(tmp_path):
    res = invoke(["grid", "--settings", "Nowhere-v3:5", *GRID_TINY, "--out", str(tmp_path / "grid")])
    assert res.exit_code == 1 and len(res.output.strip().splitlines()) == 1, res.output
    assert "unknown task 'Nowhere-v3'" in res.output and "needs --env-module" in res.output
    assert not (tmp_path / "grid").exists()


@pytest.mark.slow
def test_grid_of_a_registered_task_on_ray_registers_it_in_the_workers(tmp_path):
    """Ray's workers are processes of their own: each imports --env-module's file before its group."""
    import subprocess
    import sys

    out = tmp_path / "grid"
    res = subprocess.run([sys.executable, "-c", "from taichi_vox.cli import main; main()", "grid", "--env-module",
                          str(EXAMPLE), "--settings", f"{TASK}:5", *GRID_TINY, "--out", str(out),
                          "--ray-address", "local", "--max-parallel", "1"],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert "retrain: 1/1 done" in res.stdout
    assert json.loads((out / "coopt" / f"{TASK}-5-fixed" / "seed1" / "config.json").read_text())["env"] == TASK


LANDSCAPE_TINY = ["--env", TASK, "--size", "3", "--sample", "3", "--generations", "1", "--population", "2",
                  "--steps", "20", "--arch", "cpu", "--no-figures"]


def test_landscape_and_simulate_of_a_registered_task(tmp_path):
    out = tmp_path / "landscape"
    res = invoke(["landscape", "--env-module", str(EXAMPLE), *LANDSCAPE_TINY, "--out", str(out)])
    assert res.exit_code == 0 and "1 of 1 chunks finished" in res.output, res.output
    plan = json.loads((out / "landscape.json").read_text())
    assert plan["env"] == TASK and [t["weight"] for t in plan["task"]["reward"]] == [1.0, -0.2, 0.5]
    plan["task"]["reward"][2]["weight"] = 0.7  # as if the file's task had changed since
    (out / "landscape.json").write_text(json.dumps(plan))
    changed = invoke(["landscape", "--env-module", str(EXAMPLE), *LANDSCAPE_TINY, "--out", str(out)])
    assert changed.exit_code == 1 and "task" in changed.output, changed.output
    assert len(changed.output.strip().splitlines()) == 1, changed.output
    scored = invoke(["simulate", "--env-module", str(EXAMPLE), "--env", TASK, "--steps", "20", "--arch", "cpu"])
    assert scored.exit_code == 0 and scored.output.count("fitness") == 3, scored.output


@pytest.mark.slow
def test_landscape_of_a_registered_task_on_ray_registers_it_in_the_workers(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "landscape"
    res = subprocess.run([sys.executable, "-c", "from taichi_vox.cli import main; main()", "landscape",
                          "--env-module", str(EXAMPLE), *LANDSCAPE_TINY, "--out", str(out),
                          "--ray-address", "local", "--shards", "1"],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert "1 of 1 chunks finished" in res.stdout and (out / "landscape.parquet").exists()
