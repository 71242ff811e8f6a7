"""Helpers of the documentation tests: the repository's paths, fenced code blocks of a page, and
a `tvox` launcher that runs this checkout's package with the test's Python."""
from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
TUTORIALS = DOCS / "tutorials"
# Fence languages the tutorials' runner executes; others (console, text) are shown, not run.
RUN_LANGUAGES = ("bash", "python")

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<lang>[\w+-]*)[^\n]*$")


@dataclass(frozen=True)
class CodeBlock:
    lang: str
    code: str
    line: int  # 1-based line of the opening fence

    def where(self, page: Path) -> str:
        return f"{page.relative_to(ROOT)}:{self.line} ({self.lang})"


def code_blocks(text: str) -> list[CodeBlock]:
    """Every fenced block of a Markdown text, in order, dedented to its fence's indent (blocks
    inside tabs and admonitions are indented)."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, start = m["indent"], m["fence"], i
        body, i = [], i + 1
        while i < len(lines) and not (lines[i].strip().startswith(fence) and lines[i].strip().strip(fence[0]) == ""):
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i].lstrip())
            i += 1
        if i == len(lines):
            raise ValueError(f"line {start + 1}: a code fence {fence} that never closes")
        blocks.append(CodeBlock(m["lang"].lower(), "\n".join(body) + "\n", start + 1))
        i += 1
    return blocks


def tutorial_pages() -> list[Path]:
    return sorted(p for p in TUTORIALS.glob("*.md") if p.name != "index.md")


def tvox_launcher(bin_dir: Path) -> Path:
    """Write bin_dir/tvox: this interpreter running this checkout's `taichi_vox.cli:main`, so
    the tutorials test the code beside them, not whatever `tvox` is installed."""
    bin_dir.mkdir(parents=True, exist_ok=True)
    path = bin_dir / "tvox"
    path.write_text(f"#!/bin/sh\nexec {sys.executable} -c 'import sys; from taichi_vox.cli import main; "
                    f"sys.exit(main(prog_name=\"tvox\"))' \"$@\"\n")
    path.chmod(0o755)
    return path


def checkout_env(bin_dir: Path) -> dict:
    """The environment of a tutorial's commands: this checkout first on PYTHONPATH, the launcher
    first on PATH, figures drawn without a display."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["PATH"] = os.pathsep.join([str(bin_dir), os.path.dirname(sys.executable), env.get("PATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env
