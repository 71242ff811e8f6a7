"""Shared test setup: one Taichi CPU runtime per test process (kernels compile once); the tests'
own packages (``reference``: the NumPy task definitions) importable from every test folder; the
tests marked ``slow`` (the Vulkan backend on lavapipe, the tutorials, Ray clusters: about two
thirds of the suite's time) run only when asked, as CI does (`.ci/run` sets TVOX_SLOW_TESTS=1)."""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from taichi_vox.kernels.runtime import ensure_runtime

SLOW_TESTS_ENV = "TVOX_SLOW_TESTS"


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help=f"also run the tests marked slow (as CI does; or set {SLOW_TESTS_ENV}=1)")


def run_slow_tests(config) -> bool:
    return config.getoption("--slow") or os.environ.get(SLOW_TESTS_ENV, "") not in ("", "0")


def pytest_report_header(config):
    if not run_slow_tests(config):
        return f"tests marked slow are deselected: {SLOW_TESTS_ENV}=1 (or --slow) runs them, as CI does"


def pytest_collection_modifyitems(config, items):
    if run_slow_tests(config):
        return
    slow = [item for item in items if "slow" in item.keywords]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if "slow" not in item.keywords]


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    ensure_runtime("cpu")
    yield
