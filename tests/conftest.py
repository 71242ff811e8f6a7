"""Shared test setup: one Taichi CPU runtime per test process (kernels compile once); the tests'
own packages (``reference``: the NumPy task definitions) importable from every test folder."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from taichi_vox.kernels.runtime import ensure_runtime


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    ensure_runtime("cpu")
    yield
