"""The one convention of the timing benches' child processes: a child prints its measurements as
one line ``RESULT <json>``; the parent runs it and reads that line back."""
from __future__ import annotations

import json
import subprocess


def run_child(args: list[str], what: str, **run_kwargs) -> dict:
    """Run `args` (captured, text) and return its RESULT line's object; a child that printed
    none fails with `what` and the ends of its output."""
    proc = subprocess.run(args, capture_output=True, text=True, **run_kwargs)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    raise RuntimeError(f"{what} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
