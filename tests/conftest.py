"""Shared test setup: one Taichi CPU runtime per test process (kernels compile once)."""
import pytest

from taichi_vox.kernels.runtime import ensure_runtime


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    ensure_runtime("cpu")
    yield
