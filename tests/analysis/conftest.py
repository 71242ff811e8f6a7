"""Fixtures of the analysis tests: a session-wide set of synthetic run directories."""
import pytest

from synthetic_runs import write_synthetic_runs


@pytest.fixture(scope="session")
def synthetic_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic_runs")
    write_synthetic_runs(root, settings=(("walker", 5), ("bridge", 7)), seeds=range(1, 7),
                         generations=40, fixed_on_modular=True)
    return root


@pytest.fixture(scope="session")
def synthetic_data(synthetic_root):
    from taichi_vox.analysis import load_runs

    return load_runs(synthetic_root)
