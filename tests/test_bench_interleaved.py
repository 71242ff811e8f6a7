"""bench/interleaved_kernels.py: two trees stepped (or evaluated) in one process agree bit for bit
when they are the same code, and the script says NO (exit status 1) when one tree computes other episodes."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "bench" / "interleaved_kernels.py"
TINY = ["--tasks", "Walker-v0", "--envs", "2", "--rounds", "2", "--block", "1"]


def run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=600,
                          cwd=REPO)


def test_bad_tree_is_a_one_line_error(tmp_path):
    proc = run("--base", str(tmp_path), *TINY)
    assert proc.returncode == 2
    assert "no taichi_vox package there" in proc.stderr.strip().splitlines()[-1]


@pytest.mark.slow
def test_same_code_is_identical_and_other_physics_is_not(tmp_path):
    same = run("--base", str(REPO), *TINY)
    assert same.returncode == 0, same.stderr[-2000:]
    assert "| Walker-v0 |" in same.stdout and same.stdout.rstrip().splitlines()[-3].endswith("| yes |")
    same_evaluate = run("--base", str(REPO), "--evaluate", "--tasks", "walker", "--envs", "2", "--rounds", "2",
                        "--block", "2")
    assert same_evaluate.returncode == 0, same_evaluate.stderr[-2000:]
    assert same_evaluate.stdout.rstrip().splitlines()[-3].endswith("| yes |")

    other = tmp_path / "tree"
    shutil.copytree(REPO / "taichi_vox", other / "taichi_vox", ignore=shutil.ignore_patterns("__pycache__"))
    config = other / "taichi_vox" / "physics_config.py"
    text = config.read_text()
    assert "drag: float = 0.1 " in text
    config.write_text(text.replace("drag: float = 0.1 ", "drag: float = 0.3 "))  # a run-time constant
    differ = run("--base", str(other), *TINY)
    assert differ.returncode == 1, differ.stderr[-2000:]
    assert differ.stdout.rstrip().splitlines()[-3].endswith("| NO |")
    differ_evaluate = run("--base", str(other), "--evaluate", "--tasks", "walker", "--envs", "2", "--rounds", "2",
                          "--block", "20")
    assert differ_evaluate.returncode == 1, differ_evaluate.stderr[-2000:]
    assert differ_evaluate.stdout.rstrip().splitlines()[-3].endswith("| NO |")
