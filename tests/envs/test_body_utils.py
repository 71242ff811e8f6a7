"""EvoGym's body utilities (envs.body_utils), checked without EvoGym at test time.

Arrays marked "EvoGym 2.0.0" were produced once by `evogym.utils` on the same inputs; the
same comparison over 200 random bodies (connectivity, is_connected, has_actuator) and 300
seeded `sample_robot` calls (identical bodies) was run by hand against EvoGym 2.0.0.
"""
import random

import numpy as np
import pytest

from taichi_vox.envs import body_utils as bu
from taichi_vox.envs.body_utils import (
    VOXEL_TYPES,
    draw,
    get_full_connectivity,
    get_uniform,
    has_actuator,
    is_connected,
    sample_robot,
)

# a 3x3 body and the 4x5 body of test_voxel_object, with EvoGym 2.0.0's get_full_connectivity
K = np.array([[3, 0, 1], [1, 4, 0], [2, 0, 3]])
K_CONN = np.array([[0, 3, 3], [3, 4, 6]])
MIXED = np.array([[1, 2, 3, 4, 0], [4, 0, 2, 1, 3], [3, 3, 0, 0, 2], [0, 1, 4, 2, 2]])
MIXED_CONN = np.array([
    [0, 0, 1, 2, 2, 3, 5, 7, 8, 9, 10, 11, 14, 16, 17, 18],
    [1, 5, 2, 3, 7, 8, 10, 8, 9, 14, 11, 16, 19, 17, 18, 19],
])
# EvoGym 2.0.0: random.seed(0); evogym.sample_robot((5, 5))[0]
SEED0_5X5 = np.array([
    [3, 3, 0, 0, 1],
    [0, 3, 0, 1, 2],
    [4, 1, 0, 3, 2],
    [0, 4, 4, 3, 4],
    [0, 3, 4, 2, 1],
], dtype=np.float64)


def _adjacent_pairs(body):
    """Reference: all (a, b), a < b, of 4-adjacent non-empty cells, sorted."""
    body = np.asarray(body)
    H, W = body.shape
    out = set()
    for r in range(H):
        for c in range(W):
            if body[r, c] == 0:
                continue
            for rr, cc in ((r, c + 1), (r + 1, c)):
                if rr < H and cc < W and body[rr, cc] != 0:
                    out.add((r * W + c, rr * W + cc))
    return sorted(out)


# --- constants and get_uniform -------------------------------------------------------------

def test_voxel_types():
    assert VOXEL_TYPES == {"EMPTY": 0, "RIGID": 1, "SOFT": 2, "H_ACT": 3, "V_ACT": 4, "FIXED": 5}


@pytest.mark.parametrize("x", [1, 2, 5, 7, 100])
def test_get_uniform(x):
    u = get_uniform(x)
    assert u.shape == (x,) and u.dtype == np.float64
    assert np.allclose(u, 1.0 / x)
    assert np.isclose(u.sum(), 1.0)


@pytest.mark.parametrize("x", [0, -3])
def test_get_uniform_refuses_non_positive(x):
    with pytest.raises(ValueError):
        get_uniform(x)
    with pytest.raises(AssertionError):  # what EvoGym's assert raises
        get_uniform(x)


# --- draw ----------------------------------------------------------------------------------

WEIGHTS = np.array([1.0, 0.0, 5.0, 4.0, 2.0])  # relative, unnormalised, one zero


def _check_frequencies(samples):
    p = WEIGHTS / WEIGHTS.sum()
    n = len(samples)
    counts = np.bincount(samples, minlength=len(p))
    assert counts[1] == 0  # weight zero is never drawn
    # every bin within 5 binomial standard deviations (two-sided p ~ 6e-7 per bin)
    sd = np.sqrt(n * p * (1 - p))
    assert np.all(np.abs(counts - n * p) <= 5 * sd + 1e-12), (counts, n * p)


def test_draw_frequencies_global_random():
    random.seed(1234)
    samples = [draw(WEIGHTS) for _ in range(20000)]
    assert all(isinstance(s, int) for s in samples)
    _check_frequencies(samples)


def test_draw_frequencies_generator():
    rng = np.random.default_rng(1234)
    _check_frequencies([draw(WEIGHTS, rng=rng) for _ in range(20000)])


def test_draw_accepts_lists_and_leaves_input_alone():
    pd = [0.0, 0.0, 3.0]
    assert draw(pd) == 2
    w = WEIGHTS.copy()
    draw(w)
    assert np.array_equal(w, WEIGHTS)


def test_draw_generator_does_not_touch_global_random():
    random.seed(5)
    state = random.getstate()
    draw(WEIGHTS, rng=np.random.default_rng(0))
    assert random.getstate() == state
    a = [draw(WEIGHTS, rng=np.random.default_rng(9)) for _ in range(3)]
    b = [draw(WEIGHTS, rng=np.random.default_rng(9)) for _ in range(3)]
    assert a == b


def test_draw_edge_uniforms():
    p = np.array([0.0, 1.0, 2.0, 0.0])
    # a uniform of exactly 0 must not pick the leading zero-weight entry
    assert bu._pick(p / p.sum(), np.array([0.0]))[0] == 1
    # a running sum rounded below the uniform gives the last positive-weight entry, not None
    q = np.array([0.25, 0.75 - 1e-12, 0.0])
    u = 1.0 - 1e-13  # above the running sum's end (1 - 1e-12), below 1
    assert np.cumsum(q)[-1] < u < 1.0
    assert bu._pick(q, np.array([u]))[0] == 1


@pytest.mark.parametrize("pd", [[], [0.0, 0.0], [1.0, -0.5], [1.0, np.nan], [np.inf, 1.0], [[0.5, 0.5]]])
def test_draw_refuses_bad_weights(pd):
    with pytest.raises(ValueError):
        draw(pd)


def test_draw_refuses_bad_rng():
    with pytest.raises(TypeError):
        draw(WEIGHTS, rng=42)


# --- is_connected and has_actuator ---------------------------------------------------------

@pytest.mark.parametrize("body, expected", [
    ([[3]], True),
    ([[0]], False),
    (np.zeros((3, 4)), False),
    ([[1, 1, 1], [1, 0, 1], [1, 1, 1]], True),  # ring around a hole
    ([[1, 0], [0, 1]], False),  # diagonal only
    ([[3, 0, 4]], False),
    ([[3, 3, 0], [0, 4, 4], [0, 0, 2]], True),
    ([[0, 0, 0], [0, 2, 0], [0, 0, 0]], True),
    (K, False),  # EvoGym 2.0.0: the 1 at (0, 2) is isolated
    (MIXED, True),  # EvoGym 2.0.0
    (np.array([[1.0, 2.0], [0.0, 3.0]]), True),
])
def test_is_connected(body, expected):
    assert is_connected(np.asarray(body)) is expected


def test_is_connected_large_snake():
    """A 60x60 serpentine (about 1800 cells in one path): no recursion limit."""
    body = np.zeros((60, 60), dtype=int)
    body[::2, :] = 2
    for r in range(1, 60, 2):
        body[r, 59 if r % 4 == 1 else 0] = 2
    assert is_connected(body)
    body[30, 59] = body[30, 0] = 0
    body[29, :] = 0
    assert not is_connected(body)


@pytest.mark.parametrize("body, expected", [
    ([[3]], True),
    ([[4]], True),
    ([[1, 2], [2, 1]], False),
    ([[0, 0], [0, 0]], False),
    ([[5, 1], [2, 0]], False),  # fixed is not an actuator
    (np.array([[1.0, 4.0]]), True),
    (MIXED, True),
])
def test_has_actuator(body, expected):
    assert has_actuator(np.asarray(body)) is expected


# --- get_full_connectivity -----------------------------------------------------------------

@pytest.mark.parametrize("body, expected", [(K, K_CONN), (MIXED, MIXED_CONN)])
def test_full_connectivity_known_bodies(body, expected):
    conn = get_full_connectivity(body)
    assert conn.shape == expected.shape and conn.dtype == np.int64
    assert np.array_equal(conn, expected)
    assert np.array_equal(get_full_connectivity(body.astype(np.float64)), expected)


def test_full_connectivity_full_grid_order():
    conn = get_full_connectivity(np.full((2, 3), 3))
    # row-major cells, each: right neighbour, then lower neighbour
    assert conn.T.tolist() == [[0, 1], [0, 3], [1, 2], [1, 4], [2, 5], [3, 4], [4, 5]]


@pytest.mark.parametrize("body", [np.zeros((2, 2)), np.array([[3]]), np.array([[3, 0, 4]]), np.array([[1], [0], [2]])])
def test_full_connectivity_no_pairs(body):
    """EvoGym 2.0.0 returns a float64 (2, 0) array when there is no pair."""
    conn = get_full_connectivity(body)
    assert conn.shape == (2, 0) and conn.dtype == np.float64


def test_full_connectivity_random_bodies():
    rng = np.random.default_rng(3)
    for _ in range(100):
        h, w = rng.integers(1, 9, size=2)
        body = np.where(rng.random((h, w)) < rng.uniform(0.2, 1.0), rng.integers(1, 5, size=(h, w)), 0)
        conn = get_full_connectivity(body)
        pairs = [tuple(p) for p in conn.T.tolist()]
        assert pairs == _adjacent_pairs(body)  # every adjacent pair once, in sorted order


# --- sample_robot --------------------------------------------------------------------------

@pytest.mark.parametrize("shape", [(1, 1), (1, 4), (3, 2), (5, 5), (7, 3)])
def test_sample_robot_valid(shape):
    random.seed(11)
    for _ in range(10):
        robot, conn = sample_robot(shape)
        assert robot.shape == shape and robot.dtype == np.float64
        assert set(np.unique(robot)) <= {0.0, 1.0, 2.0, 3.0, 4.0}
        assert is_connected(robot) and has_actuator(robot)
        assert np.array_equal(conn, get_full_connectivity(robot)) and conn.dtype == get_full_connectivity(robot).dtype


def test_sample_robot_matches_evogym_seeded():
    random.seed(0)
    robot, conn = sample_robot((5, 5))
    assert np.array_equal(robot, SEED0_5X5)
    assert np.array_equal(conn, get_full_connectivity(SEED0_5X5))


def test_sample_robot_is_first_accepted_independent_draw():
    """The retry rule: cells drawn row-major from `pd`, the whole matrix redrawn until valid."""
    pd = np.array([0.6, 0.2, 0.2, 0.2, 0.2])
    for seed in range(20):
        random.seed(seed)
        while True:
            expected = np.array([[draw(pd) for _ in range(4)] for _ in range(4)], dtype=float)
            if is_connected(expected) and has_actuator(expected):
                break
        random.seed(seed)
        robot, _ = sample_robot((4, 4))  # default pd = the weights above
        assert np.array_equal(robot, expected)


def test_sample_robot_custom_pd_and_rng():
    pd = np.array([0.0, 0.0, 0.0, 1.0, 0.0])  # only horizontal actuators
    robot, conn = sample_robot((3, 4), pd, rng=np.random.default_rng(0))
    assert np.all(robot == 3) and conn.shape == (2, 17)
    pd = np.array([0.2, 0.0, 0.5, 0.0, 0.3])
    for _ in range(10):
        robot, _ = sample_robot((4, 4), pd=pd)
        assert not np.isin(robot, (1, 3)).any()


def test_sample_robot_rng_reproducible_and_global_untouched():
    random.seed(2)
    state = random.getstate()
    a = sample_robot((5, 5), rng=np.random.default_rng(42))
    b = sample_robot((5, 5), rng=np.random.default_rng(42))
    assert random.getstate() == state
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_sample_robot_default_distribution():
    """Unconditioned cells of accepted 1x1 bodies: only actuators pass, 3 and 4 equally likely."""
    rng = np.random.default_rng(8)
    vals = np.array([sample_robot((1, 1), rng=rng)[0][0, 0] for _ in range(4000)])
    assert set(np.unique(vals)) == {3.0, 4.0}
    n3 = int((vals == 3).sum())
    assert abs(n3 - 2000) <= 5 * np.sqrt(4000 * 0.25)


@pytest.mark.parametrize("pd", [
    np.array([1.0, 1.0, 1.0, 0.0, 0.0]),  # no actuator
    np.array([1.0, 0.0, 0.0, 0.0, 0.0]),  # only empty
    np.array([1.0, 1.0, 1.0, 1.0]),  # wrong shape
    np.zeros(5),
    np.array([1.0, -1.0, 1.0, 1.0, 1.0]),
])
def test_sample_robot_refuses_impossible_pd(pd):
    with pytest.raises(ValueError):
        sample_robot((3, 3), pd)


@pytest.mark.parametrize("shape", [(0, 3), (3, 0), (-1, 2), (3,), 5])
def test_sample_robot_refuses_bad_shape(shape):
    with pytest.raises(ValueError):
        sample_robot(shape)


def test_exported_from_envs():
    import taichi_vox.envs as envs

    for name in ("VOXEL_TYPES", "get_uniform", "draw", "sample_robot", "is_connected", "has_actuator",
                 "get_full_connectivity"):
        assert getattr(envs, name) is getattr(bu, name)
