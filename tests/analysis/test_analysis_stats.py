"""Bootstrap CIs, rank-sum marks, time to 85%, t-SNE and intra-cluster distances."""
import numpy as np
import pandas as pd
import pytest
from scipy.stats import ranksums

from taichi_vox.analysis import stats as S


def test_bootstrap_ci_contains_mean_and_is_deterministic():
    x = np.random.default_rng(3).normal(7.0, 1.0, size=10)
    m, lo, hi = S.bootstrap_ci(x, n_boot=1000, seed=0)
    assert m == pytest.approx(x.mean())
    assert lo < m < hi
    assert S.bootstrap_ci(x, n_boot=1000, seed=0) == (m, lo, hi)
    assert S.bootstrap_ci(x, n_boot=1000, seed=1) != (m, lo, hi)
    m2, lo2, hi2 = S.bootstrap_ci(x, n_boot=200, ci=0.5, seed=0)
    assert hi2 - lo2 < hi - lo  # narrower interval for a lower level
    assert S.bootstrap_ci([4.0]) == (4.0, 4.0, 4.0)
    assert all(np.isnan(S.bootstrap_ci([])))
    assert S.bootstrap_ci([2.0, np.nan, 4.0])[0] == 3.0


def test_bootstrap_curve_ci():
    rng = np.random.default_rng(0)
    mat = np.cumsum(rng.random((8, 50)), axis=1)
    mean, lo, hi = S.bootstrap_curve_ci(mat, n_boot=500, seed=2)
    assert mean.shape == lo.shape == hi.shape == (50,)
    assert np.all(lo <= mean + 1e-12) and np.all(mean <= hi + 1e-12)
    again = S.bootstrap_curve_ci(mat, n_boot=500, seed=2, chunk=7)  # chunking does not matter
    assert np.allclose(again[1], lo) and np.allclose(again[2], hi)
    # one column equals bootstrap_ci with the same seed
    m, l, h = S.bootstrap_ci(mat[:, 10], n_boot=500, seed=2)
    assert (l, h) == pytest.approx((lo[10], hi[10]))


def test_mean_curves_cut_to_common_length():
    rows = []
    for run, n in (("a", 5), ("b", 4)):
        for g in range(n):
            rows.append({"run": run, "setting": "W5", "group": "fixed", "seed": 1, "generation": g,
                         "best_fitness": float(g)})
    curves = S.mean_curves(S.best_so_far(pd.DataFrame(rows)), n_boot=100)
    assert curves["generation"].tolist() == [0, 1, 2, 3]
    assert curves["mean"].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert (curves["n_runs"] == 2).all()


@pytest.mark.parametrize("p, mark", [
    (0.0, "***"), (0.00099, "***"), (0.001, "**"), (0.0049, "**"), (0.005, "*"), (0.0499, "*"),
    (0.05, "ns"), (0.44, "ns"), (1.0, "ns"), (float("nan"), "ns"), (None, "ns"),
])
def test_significance_marks(p, mark):
    assert S.significance_mark(p) == mark


def test_ranksum_test_matches_scipy():
    a, b = [9.1, 9.5, 9.7, 10.0, 9.3, 9.9], [7.0, 7.2, 6.9, 7.5, 8.1, 7.7]
    st, p, mark = S.ranksum_test(a, b)
    ref = ranksums(a, b)
    assert st == pytest.approx(ref.statistic) and p == pytest.approx(ref.pvalue)
    assert mark == S.significance_mark(ref.pvalue) == "**"  # P = 0.0039 for 6 vs 6 fully separated
    assert S.ranksum_test([], b)[2] == "ns"
    df = S.pairwise_ranksums({"x": a, "y": b, "z": a})
    assert list(zip(df["group_a"], df["group_b"])) == [("x", "y"), ("x", "z"), ("y", "z")]
    assert df.loc[1, "mark"] == "ns"


def test_generations_to_fraction_hand_made():
    g = np.arange(6)
    # final 10 -> threshold 8.5: first reached at generation 4
    assert S.generations_to_fraction(g, [5, 6, 7, 8, 9, 10]) == 4
    # exactly at the threshold counts
    assert S.generations_to_fraction(g, [5, 6, 7, 8.5, 9, 10]) == 3
    # non-monotone input: the running maximum is used (a dip does not delay)
    assert S.generations_to_fraction(g, [5, 9, 2, 3, 4, 10]) == 1
    # generations need not start at 0; unsorted input is sorted
    assert S.generations_to_fraction([12, 10, 11], [10.0, 1.0, 9.0]) == 11
    # instantly there
    assert S.generations_to_fraction([0, 1], [10.0, 10.0]) == 0
    # other fraction
    assert S.generations_to_fraction(g, [0, 1, 2, 3, 4, 10], fraction=0.3) == 3
    assert np.isnan(S.generations_to_fraction(g, [-5, -4, -3, -3, -2, -1]))  # negative final
    assert np.isnan(S.generations_to_fraction([], []))
    with pytest.raises(ValueError):
        S.generations_to_fraction([0, 1], [1.0])


def test_generations_to_85_table():
    rows = []
    for run, curve in (("a", [1, 2, 9, 10]), ("b", [5, 5, 5, 5])):
        for k, v in enumerate(curve):
            rows.append({"run": run, "setting": "W5", "group": "fixed", "seed": 1, "generation": k,
                         "best_fitness": float(v)})
    t = S.generations_to_85(pd.DataFrame(rows)).set_index("run")
    assert t.loc["a", "generation_to_85"] == 2 and t.loc["b", "generation_to_85"] == 0
    assert t.loc["a", "threshold"] == pytest.approx(8.5)


def test_one_hot_bodies():
    bodies = [np.array([[0, 1], [3, 4]]), np.array([[2, 2], [0, 0]])]
    X = S.one_hot_bodies(bodies)
    assert X.shape == (2, 2 * 2 * 5)
    assert np.all(X.reshape(2, 4, 5).sum(axis=2) == 1)
    assert X[0, 0] == 1 and X[0, 5 + 1] == 1 and X[0, 5] == 0  # cells (0,0)=0 and (0,1)=1
    with pytest.raises(ValueError):
        S.one_hot_bodies([np.array([[7]])])


def _clustered_bodies(rng):
    base = rng.integers(0, 5, size=(5, 5))
    tight = []
    for _ in range(8):
        b = base.copy()
        r, c = rng.integers(0, 5, 2)
        b[r, c] = (b[r, c] + 1) % 5
        tight.append(b)
    spread = [rng.integers(0, 5, size=(5, 5)) for _ in range(8)]
    return tight, spread


def test_tsne_shape_determinism_and_cluster_distance():
    rng = np.random.default_rng(0)
    tight, spread = _clustered_bodies(rng)
    X = S.one_hot_bodies(tight + spread)
    emb = S.tsne_embedding(X, seed=0)
    assert emb.shape == (16, 2) and np.all(np.isfinite(emb))
    assert np.allclose(S.tsne_embedding(X, seed=0), emb)
    d = S.intra_cluster_distances(emb, ["tight"] * 8 + ["spread"] * 8)
    assert list(d) == ["tight", "spread"]
    assert d["tight"] < d["spread"]


def test_tsne_small_n_and_degenerate():
    assert S.tsne_embedding(np.zeros((0, 4))).shape == (0, 2)
    assert S.tsne_embedding(np.ones((1, 4))).shape == (1, 2)
    assert np.all(S.tsne_embedding(np.ones((4, 6))) == 0)  # identical points
    for n in (2, 3, 5):
        X = np.random.default_rng(n).random((n, 6))
        assert S.tsne_embedding(X).shape == (n, 2)
    assert S.default_perplexity(3) == 1.0
    assert S.default_perplexity(20) == pytest.approx(19 / 3)
    assert S.default_perplexity(1000) == 30.0


def test_intra_cluster_distance_values():
    emb = np.array([[0, 0], [3, 4], [10, 10], [10, 10], [100, 100]], dtype=float)
    d = S.intra_cluster_distances(emb, ["a", "a", "b", "b", "c"])
    assert d["a"] == pytest.approx(5.0) and d["b"] == 0.0 and np.isnan(d["c"])


def test_tsne_bodies_per_setting(synthetic_data):
    pts, dists = S.tsne_bodies(synthetic_data.runs, seed=0)
    assert set(pts["setting"]) == {"W5", "B7"}
    assert len(pts) == 2 * 2 * 6  # 2 settings x (fixed, modular) x 6 seeds
    assert set(dists["group"]) == {"fixed", "modular"}
    d = dists.set_index(["setting", "group"])["intra_distance"]
    # synthetic fixed champions are near-identical, modular ones random
    assert d["W5", "fixed"] < d["W5", "modular"] and d["B7", "fixed"] < d["B7", "modular"]
