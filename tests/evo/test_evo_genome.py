"""Body and controller mutation."""
import numpy as np
import pytest
import torch

from taichi_vox.envs.bodies import body_problem, is_connected
from taichi_vox.evo import (body_is_valid, is_bottom_left, mutate_body, mutate_weights, random_body,
                            shift_bottom_left)
from taichi_vox.evo.genome import _sweep


def _check_valid(body, size):
    assert body.shape == (size, size)
    assert body.min() >= 0 and body.max() <= 4
    assert is_connected(body)
    assert 5 * (body != 0).sum() >= body.size  # >= 20% filled
    assert np.isin(body, (3, 4)).sum() >= 2
    assert is_bottom_left(body)
    assert body_problem(body) is None


@pytest.mark.parametrize("size", [3, 5, 7, 10])
def test_random_bodies_are_valid(size):
    rng = np.random.default_rng(size)
    n = 1000 if size <= 5 else 300
    seen = set()
    for _ in range(n):
        b = random_body(size, rng)
        _check_valid(b, size)
        seen.add(b.tobytes())
    assert len(seen) > n * (0.3 if size == 3 else 0.9)  # diverse (3x3 holds few small bodies)


@pytest.mark.parametrize("size", [3, 5, 7])
def test_mutation_chain_stays_valid_and_changes(size):
    rng = np.random.default_rng(100 + size)
    body = random_body(size, rng)
    for _ in range(2000):
        child = mutate_body(body, rng)
        _check_valid(child, size)
        assert not np.array_equal(child, body)
        body = child


def test_mutation_only_touches_few_cells():
    rng = np.random.default_rng(1)
    body = random_body(7, rng)
    diffs = []
    for _ in range(500):
        child = mutate_body(body, rng)
        diffs.append((child != body).sum())
    # most offspring stay close to the parent (one sweep flips ~10% of cells; a shift moves more)
    assert np.median(diffs) <= 10


def test_sweep_changes_to_a_different_uniform_material():
    rng = np.random.default_rng(2)
    counts = np.zeros((5, 5))
    for _ in range(3000):
        body = np.full((5, 5), 2, dtype=np.int64)  # all soft: swaps never break connectivity
        before = body.copy()
        _sweep(body, rng, 0.1)
        changed = body != before
        for new in body[changed]:
            counts[2, new] += 1
        assert is_connected(body)
    row = counts[2]
    assert row[2] == 0  # never the same material
    # removals of interior voxels can be refused (disconnect), so only compare the other three
    others = row[[1, 3, 4]] / row[[1, 3, 4]].sum()
    assert np.allclose(others, 1 / 3, atol=0.03)
    assert row[0] > 0
    # ~10% of cells flip
    total_changes = row.sum()
    assert 0.07 * 25 * 3000 < total_changes < 0.11 * 25 * 3000


def test_removal_that_disconnects_is_refused():
    rng = np.random.default_rng(0)
    for _ in range(500):
        body = np.zeros((3, 3), dtype=np.int64)
        body[2, :] = [3, 2, 4]  # a bar: removing the middle disconnects it
        _sweep(body, rng, 1.0)
        assert is_connected(body)


def test_shift_bottom_left():
    b = np.zeros((4, 4), dtype=np.int64)
    b[0, 2] = 3
    b[1, 2:4] = [1, 4]
    s = shift_bottom_left(b)
    expected = np.zeros((4, 4), dtype=np.int64)
    expected[2, 0] = 3
    expected[3, 0:2] = [1, 4]
    assert np.array_equal(s, expected)
    assert np.array_equal(shift_bottom_left(s), s)
    assert is_bottom_left(s) and not is_bottom_left(b)


def test_body_is_valid_rules():
    b = np.zeros((5, 5), dtype=np.int64)
    b[4, :4] = [3, 3, 1, 1]
    assert not body_is_valid(b)  # 4 of 25 < 20%
    b[4, 4] = 2
    assert body_is_valid(b)
    b2 = b.copy()
    b2[4, 1] = 1
    assert not body_is_valid(b2)  # one actuator only
    b3 = b.copy()
    b3[4, 2] = 0
    b3[0, 0] = 2
    assert not body_is_valid(b3)  # disconnected


def test_mutation_is_deterministic_per_seed():
    a = [random_body(5, np.random.default_rng(9)) for _ in range(3)]
    assert all(np.array_equal(a[0], x) for x in a)


def test_mutate_weights():
    g = torch.Generator().manual_seed(0)
    w = torch.zeros(20000, dtype=torch.float64)
    m = mutate_weights(w, g, 0.1)
    assert m.shape == w.shape and m.dtype == torch.float64
    assert abs(float(m.std()) - 0.1) < 0.003 and abs(float(m.mean())) < 0.003
    assert torch.equal(w, torch.zeros_like(w))  # parent untouched
    empty = torch.zeros(0, dtype=torch.float64)
    state = g.get_state()
    assert mutate_weights(empty, g).shape == (0,)
    assert torch.equal(g.get_state(), state)
    g1, g2 = torch.Generator().manual_seed(4), torch.Generator().manual_seed(4)
    assert torch.equal(mutate_weights(w[:10], g1), mutate_weights(w[:10], g2))
