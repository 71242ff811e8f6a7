"""Every `bash` and `python` block of the tutorial pages runs, in page order, in a fresh
directory per page: the tutorials' commands are the documentation's promise, so they are tested
as written (their budgets are tiny by design: a few generations of a few robots)."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
import time

import pytest

from docs_site import RUN_LANGUAGES, checkout_env, code_blocks, tutorial_pages, tvox_launcher

# A page that needs an optional extra, and which: skipped, with the reason, where it is missing.
NEEDS = {"gymnasium-sb3.md": "stable_baselines3", "ray-cluster.md": "ray"}
BLOCK_TIMEOUT_S = 240


def test_every_tutorial_has_runnable_blocks():
    pages = tutorial_pages()
    assert len(pages) >= 6, [p.name for p in pages]
    for page in pages:
        langs = {b.lang for b in code_blocks(page.read_text())}
        assert langs & set(RUN_LANGUAGES), f"{page.name} has no bash or python block to run"


def test_code_blocks_parse_fences_and_indents():
    text = "a\n```bash\ntvox evolve\n```\n=== \"tab\"\n\n    ```python\n    x = 1\n      y\n    ```\n```text\nno\n```\n"
    blocks = code_blocks(text)
    assert [(b.lang, b.code, b.line) for b in blocks] == [
        ("bash", "tvox evolve\n", 2), ("python", "x = 1\n  y\n", 7), ("text", "no\n", 11)]
    with pytest.raises(ValueError, match="line 1: a code fence"):
        code_blocks("```bash\nnever closed\n")


@pytest.mark.slow
@pytest.mark.parametrize("page", tutorial_pages(), ids=lambda p: p.stem)
def test_tutorial_blocks_run(page, tmp_path):
    if page.name in NEEDS and importlib.util.find_spec(NEEDS[page.name]) is None:
        pytest.skip(f"{page.name} needs {NEEDS[page.name]} (pip install -e \".[test,cluster]\")")
    env = checkout_env(tmp_path / "bin")
    tvox_launcher(tmp_path / "bin")
    work = tmp_path / "work"
    work.mkdir()
    for k, block in enumerate(code_blocks(page.read_text())):
        if block.lang not in RUN_LANGUAGES:
            continue
        if block.lang == "bash":
            cmd = ["bash", "-euo", "pipefail", "-c", block.code]
        else:  # a file, as a user runs a script (Taichi reads a ti.func's source from its file)
            script = work / f"block_{k}.py"
            script.write_text(block.code)
            cmd = [sys.executable, str(script)]
        start = time.perf_counter()
        try:
            proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{block.where(page)} ran past {BLOCK_TIMEOUT_S} s:\n{block.code}")
        assert proc.returncode == 0, (f"{block.where(page)} failed (exit {proc.returncode}, "
                                      f"{time.perf_counter() - start:.0f} s):\n{block.code}\n"
                                      f"--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}")
