"""AFPO selection on hand-made populations."""
import numpy as np
import pytest

from taichi_vox.evo import afpo_select, dominance_matrix, pareto_levels, rank_weight, sample_by_rank


def test_dominance_rules():
    # 0: f5 a2 | 1: f5 a3 (older, same fitness -> dominated by 0) | 2: f6 a2 (dominates 0 and 1)
    # 3: f5 a2 id higher than 0 -> tie in both, newer (3) dominates 0
    f = [5.0, 5.0, 6.0, 5.0, 1.0]
    a = [2, 3, 2, 2, 0]
    ids = [10, 11, 12, 13, 14]
    D = dominance_matrix(f, a, ids)
    assert D[0, 1] and not D[1, 0]
    assert D[2, 0] and D[2, 1] and D[2, 3]
    assert D[3, 0] and not D[0, 3]
    assert not D[4, 2] and not D[2, 4]  # younger but far worse: no dominance either way
    assert not D.diagonal().any()


def test_tie_uses_id_not_position():
    f, a = [1.0, 1.0], [4, 4]
    assert dominance_matrix(f, a, [7, 3])[0, 1]  # id 7 is newer: it wins
    assert dominance_matrix(f, a, [3, 7])[1, 0]


def test_pareto_levels_hand_made():
    #        idx:  0    1    2    3    4    5
    f = np.array([9.0, 7.0, 8.0, 3.0, 8.0, 9.0])
    a = np.array([5, 1, 4, 0, 6, 7])
    ids = np.arange(6)
    levels = pareto_levels(f, a, ids)
    # level 0: 0 (f9 a5), 2 (f8 a4), 1 (f7 a1), 3 (f3 a0) ; 4 dominated by 2 ; 5 dominated by 0
    assert [lv.tolist() for lv in levels] == [[0, 2, 1, 3], [5, 4]]


def test_whole_levels_fill_without_randomness():
    f = np.array([9.0, 7.0, 8.0, 3.0, 8.0, 9.0])
    a = np.array([5, 1, 4, 0, 6, 7])
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    sel = afpo_select(f, a, np.arange(6), 4, rng)
    assert sel.tolist() == [0, 2, 1, 3]
    assert rng.bit_generator.state == before  # no draw when the levels fit exactly
    sel = afpo_select(f, a, np.arange(6), 6, rng)
    assert sorted(sel.tolist()) == list(range(6))


def test_partial_level_takes_best_then_samples_from_that_level():
    # level 0: a staircase of 6 (fitness up with age); level 1: two dominated ones
    f = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.5, 0.4])
    a = np.array([0, 1, 2, 3, 4, 5, 3, 2])
    ids = np.arange(8)
    rng = np.random.default_rng(3)
    for _ in range(200):
        sel = afpo_select(f, a, ids, 3, rng)
        assert len(sel) == 3 and len(set(sel.tolist())) == 3
        assert sel[0] == 5  # best-sorted member of the split level first
        assert set(sel.tolist()) <= {0, 1, 2, 3, 4, 5}
    # level 0 fits (6), level 1 (2 members) is split: its best (6) is always kept
    for _ in range(50):
        sel = afpo_select(f, a, ids, 7, rng)
        assert sorted(sel[:6].tolist()) == [0, 1, 2, 3, 4, 5]
        assert sel[6] == 6


def test_rank_biased_sampling_follows_log_weights():
    rng = np.random.default_rng(11)
    n = 6
    counts = np.zeros(n)
    draws = 40_000
    for _ in range(draws):
        counts[sample_by_rank(n, 1, rng)[0]] += 1
    w = rank_weight(np.arange(1, n))
    expected = w / w.sum()
    observed = counts[1:] / draws
    assert counts[0] == 0
    assert np.allclose(observed, expected, atol=0.01)
    assert np.all(np.diff(observed) < 0.01)  # better ranks never drawn clearly less often
    # without replacement
    for _ in range(100):
        r = sample_by_rank(n, n - 1, rng)
        assert sorted(r.tolist()) == list(range(1, n))


def test_elitism_and_youngest_on_random_populations():
    rng = np.random.default_rng(5)
    for _ in range(300):
        n = 33
        f = np.round(rng.normal(size=n), 1)  # rounding makes ties frequent
        a = rng.integers(0, 6, size=n)
        ids = rng.permutation(1000)[:n]
        sel = afpo_select(f, a, ids, 16, rng)
        assert len(set(sel.tolist())) == 16
        assert f[sel].max() == f.max()
        # a selected individual is never dominated by one from a later-filled level
        D = dominance_matrix(f, a, ids)
        levels = pareto_levels(f, a, ids)
        level_of = {int(i): k for k, lv in enumerate(levels) for i in lv}
        worst_level = max(level_of[int(i)] for i in sel)
        for i in range(n):
            if level_of[i] < worst_level:
                assert i in sel
        assert not any(D[j, i] for i in sel for j in range(n) if level_of[j] > level_of[int(i)])


def test_bad_input():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="NaN"):
        afpo_select([1.0, np.nan], [0, 0], [0, 1], 1, rng)
    with pytest.raises(ValueError, match="distinct"):
        afpo_select([1.0, 2.0], [0, 0], [0, 0], 1, rng)
    with pytest.raises(ValueError, match="survivors"):
        afpo_select([1.0, 2.0], [0, 0], [0, 1], 3, rng)
