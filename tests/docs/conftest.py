"""The documentation site, built once per test session with `mkdocs build --strict` into a
temporary directory (skipped, with the reason, where the docs extra is not installed)."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from docs_site import ROOT, checkout_env


@dataclass(frozen=True)
class BuiltSite:
    path: Path
    log: str  # mkdocs's output


@pytest.fixture(scope="session")
def built_site(tmp_path_factory) -> BuiltSite:
    missing = [m for m in ("mkdocs", "material", "mkdocstrings_handlers.python", "mkdocs_click")
               if importlib.util.find_spec(m.split(".")[0]) is None]
    if missing:
        pytest.skip(f"the docs extra is not installed (missing {', '.join(missing)}): pip install -e \".[docs]\"")
    site = tmp_path_factory.mktemp("site")
    env = checkout_env(tmp_path_factory.mktemp("bin"))
    env["NO_MKDOCS_2_WARNING"] = "1"  # Material's banner about its successor
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{log[-6000:]}"
    return BuiltSite(site, log)
