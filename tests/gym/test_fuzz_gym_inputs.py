"""Fuzzed robots for the gymnasium entry points (hypothesis): `gymnasium.make(id, body=...,
connections=...)` and `VoxelVectorEnv(bodies=...)` either build or refuse with a one-line ValueError
naming the body or the connections -- never another exception. Nothing reaches Taichi: the
simulation's constructor, which every accepted robot reaches, is replaced by a stop."""
from collections import Counter

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import taichi_vox.kernels.simulation as simulation
from taichi_vox.gym.vector import VoxelVectorEnv

CASES = Counter()
FUZZ = settings(max_examples=100, deadline=2000, database=None, suppress_health_check=[HealthCheck.too_slow])
HUGE = [10 ** 30, 2 ** 64 + 1, 1e300, float("inf"), float("nan"), None, "x"]


class _Accepted(Exception):
    pass


@pytest.fixture(scope="module", autouse=True)
def no_simulation():
    def stop(*a, **k):
        raise _Accepted

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(simulation.BatchSimulation, "__init__", stop)
        yield
    print("\nfuzzed cases per input kind:", dict(CASES))


@st.composite
def robots(draw):
    kind = draw(st.sampled_from(["matrix", "matrix", "good", "wild"]))
    if kind == "good":
        return np.array([[3, 3], [1, 4]])
    if kind == "wild":
        return draw(st.one_of(st.none(), st.integers(), st.text(max_size=3), st.floats(),
                              st.lists(st.lists(st.integers(-1, 5), max_size=3), max_size=3)))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    shape = tuple(draw(st.integers(0, 12)) for _ in range(draw(st.sampled_from([2, 2, 2, 1, 3]))))
    arr = rng.integers(-1, 6, size=shape).astype(draw(st.sampled_from(
        ["int64", "uint8", "float64", "float32", "bool", "object", "complex64", "U1"])))
    if arr.size and arr.dtype.kind in "fO" and draw(st.booleans()):
        arr.flat[0] = draw(st.sampled_from(HUGE)) if arr.dtype.kind == "O" else draw(st.sampled_from(HUGE[:5]))
    return arr


connections = st.one_of(st.none(), st.none(), st.integers(), st.text(max_size=3),
                        st.lists(st.lists(st.integers(-2, 6), min_size=2, max_size=2), max_size=4),
                        st.builds(lambda a: np.array(a, dtype=np.int64).reshape(-1, 2).T,
                                  st.lists(st.tuples(st.integers(-2, 6), st.integers(-2, 6)), max_size=4)),
                        st.builds(lambda: np.array([[0.0], [float("nan")]])))


def check(kind, call):
    CASES[kind] += 1
    try:
        call()
    except _Accepted:
        return
    except ValueError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, msg
        assert any(w in msg for w in ("body", "bodies", "connection", "grid", "needs a robot")), msg


@FUZZ
@given(robots(), connections)
def test_make_with_body(body, conn):
    check("gym.make body", lambda: gym.make("taichi_vox/Walker-v0", body=body, connections=conn, arch="cpu"))


@FUZZ
@given(st.lists(robots(), min_size=1, max_size=3), st.one_of(st.none(), connections, st.lists(connections, max_size=3)))
def test_vector_env_with_bodies(bodies, conn):
    check("VoxelVectorEnv bodies",
          lambda: VoxelVectorEnv("Walker-v0", num_envs=len(bodies), bodies=bodies, connections=conn, arch="cpu"))


def test_counts_reached():
    assert CASES["gym.make body"] >= 50 and CASES["VoxelVectorEnv bodies"] >= 50, CASES
