"""Every script in examples/ runs at a tiny budget, as a user would run it (a fresh process
from the repository root). The scripts start together and are waited for once (module fixture),
so their start-up and kernel loading overlap."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = {
    "evogym_readme.py": ["--steps", "60", "--frame", "{tmp}/frame.png"],
    "sb3_ppo_make_vec.py": ["--envs", "4", "--timesteps", "128", "--n-steps", "16"],
    "paper_workflow.py": ["--out", "{tmp}/runs", "--size", "4", "--seeds", "2", "--generations", "2",
                          "--retrain-generations", "1", "--steps", "20"],
    "custom_world_box.py": ["--robots", "6", "--steps", "60", "--top", "2", "--plot", "{tmp}/box.png"],
    "evogym_custom_env.py": ["--steps", "60", "--envs", "4", "--frame", "{tmp}/frame.png"],
}


def test_every_example_has_a_tiny_budget_here():
    assert sorted(p.name for p in (ROOT / "examples").glob("*.py")) == sorted(TINY)


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("examples")
    env = {k: v for k, v in os.environ.items() if k != "TVOX_TAICHI_BANNER"}
    procs = {}
    for name, args in TINY.items():
        (tmp / name).mkdir()
        argv = [a.replace("{tmp}", str(tmp / name)) for a in args]
        procs[name] = subprocess.Popen([sys.executable, str(ROOT / "examples" / name), *argv], cwd=ROOT, env=env,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = {}
    for name, p in procs.items():
        stdout, stderr = p.communicate(timeout=600)
        out[name] = (p.returncode, stdout, stderr)
    return tmp, out


def result(ran, name):
    tmp, out = ran
    code, stdout, stderr = out[name]
    assert code == 0, f"{name} failed:\n{stdout}\n{stderr[-3000:]}"
    assert "[Taichi]" not in stdout + stderr
    return tmp / name, stdout


@pytest.mark.slow
def test_evogym_readme_example(ran):
    tmp, stdout = result(ran, "evogym_readme.py")
    assert "ran 60 steps" in stdout and (tmp / "frame.png").stat().st_size > 0


@pytest.mark.slow
def test_sb3_ppo_on_make_vec(ran):
    _, stdout = result(ran, "sb3_ppo_make_vec.py")
    assert "4 envs (make_vec)" in stdout and "timesteps/s" in stdout and "episode return" in stdout


@pytest.mark.slow
def test_paper_workflow_from_python(ran):
    tmp, stdout = result(ran, "paper_workflow.py")
    assert stdout.count("retrained champion fitness") == 4
    for name in ("fitness_over_time", "retrain", "final_fitness"):
        assert (tmp / "runs" / "figures" / f"{name}.png").stat().st_size > 0


@pytest.mark.slow
def test_custom_world_with_a_movable_box(ran):
    tmp, stdout = result(ran, "custom_world_box.py")
    assert "scored 6 robots in one batch" in stdout and stdout.count("box moved") == 2
    assert (tmp / "box.png").stat().st_size > 0


@pytest.mark.slow
def test_evogym_tutorials_ported(ran):
    tmp, stdout = result(ran, "evogym_custom_env.py")
    assert "basic_api: 60 steps" in stdout and "SimpleWalkingEnv-v0: 60 steps" in stdout
    assert "SimpleWalkingBatched-v0: 4 envs x 60 steps" in stdout and (tmp / "frame.png").stat().st_size > 0
    assert "taichi_vox/SimpleWalkerKernel-v0: 4 envs x 60 steps" in stdout
