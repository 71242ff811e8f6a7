"""Wall time of `tvox --help` and of an argument error, before and after a change.

    python bench/cli_startup.py [--before REF] [--repeat 7]

"before" is REF (default HEAD) checked out in a temporary `git worktree` (under /work/scratch
when it exists, else the system temporary directory; removed afterwards); "after" is this
working tree. Each sample is a fresh process running the `tvox` entry point from the tree (its
directory first on sys.path), so both use the same interpreter and installed packages. Prints, per tree and
command, the median and minimum wall time over `--repeat` runs and whether the process imported
Taichi / torch and printed Taichi's banner. A benchmark, not a test: numbers depend on the load.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
COMMANDS = {
    "tvox --help": ["--help"],
    "tvox evolve --env moon (error)": ["evolve", "--env", "moon", "--size", "5", "--controller", "fixed"],
}
# Runs the entry point and reports which heavy modules it imported (after click has exited).
PROBE = """
import atexit, sys
def _report():
    mods = [m for m in ("taichi", "torch") if m in sys.modules]
    sys.stderr.write("\\nIMPORTED:" + ",".join(mods) + "\\n")
atexit.register(_report)
from taichi_vox.cli import main
main()
"""
RUN = "from taichi_vox.cli import main; main()"


def _env(tree: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("ENABLE_TAICHI_HEADER_PRINT", None)
    return env


def measure(tree: Path, args: list[str], repeat: int) -> dict:
    env = _env(tree)
    # cwd=tree: `python -c` puts the working directory ahead of PYTHONPATH on sys.path
    probe = subprocess.run([sys.executable, "-c", PROBE, *args], env=env, cwd=tree, capture_output=True,
                           text=True)
    out = probe.stdout + probe.stderr
    imported = out.rsplit("IMPORTED:", 1)[-1].strip() if "IMPORTED:" in out else "?"
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", RUN, *args], env=env, cwd=tree, capture_output=True)
        times.append(time.perf_counter() - t0)
    return {"median": statistics.median(times), "min": min(times), "imported": imported or "-",
            "banner": "[Taichi]" in out, "rc": probe.returncode}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="HEAD", help="git ref measured as 'before' (default HEAD)")
    ap.add_argument("--repeat", type=int, default=7)
    opts = ap.parse_args()
    scratch = Path("/work/scratch") if Path("/work/scratch").is_dir() else Path(tempfile.gettempdir())
    worktree = Path(tempfile.mkdtemp(prefix="cli_startup_before_", dir=scratch)) / "tree"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(worktree), opts.before],
                   check=True, capture_output=True)
    rev = subprocess.run(["git", "-C", str(worktree), "rev-parse", "--short", "HEAD"],
                         capture_output=True, text=True).stdout.strip()
    try:
        trees = {f"before ({opts.before}: {rev})": worktree, "after (working tree)": REPO}
        print("| tree | command | median s | min s | exit | imports | Taichi banner |")
        print("|---|---|---|---|---|---|---|")
        for label, tree in trees.items():
            for name, args in COMMANDS.items():
                r = measure(tree, args, opts.repeat)
                print(f"| {label} | `{name}` | {r['median']:.2f} | {r['min']:.2f} | {r['rc']} "
                      f"| {r['imported']} | {'yes' if r['banner'] else 'no'} |", flush=True)
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(worktree)],
                       capture_output=True)
        try:
            worktree.parent.rmdir()
        except OSError:
            pass
    print(f"\n{opts.repeat} runs each, {sys.executable}, {os.cpu_count()} CPUs (load-dependent).")


if __name__ == "__main__":
    main()
