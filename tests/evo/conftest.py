"""The evo tests' cheap stand-ins (`evo_fakes`) as fixtures."""
import pytest

from evo_fakes import FakeEvaluate, FakeSpec, FixedSpec


@pytest.fixture
def fake_evaluate():
    return FakeEvaluate()


@pytest.fixture
def fake_spec():
    return FakeSpec()


@pytest.fixture
def fixed_spec():
    return FixedSpec()
