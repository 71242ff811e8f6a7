"""Statistics of the paper's analyses: bootstrap CIs, rank-sum tests, time to 85%, t-SNE.

Fitness convention: every function works on fitness exactly as stored by `taichi_vox.evo`
(the paper's shifted fitness R = Δx + I(goal) - 0.01·steps + 5, so typically positive).
"Generations to reach 85% of final performance" is therefore the first generation whose
best-so-far stored fitness is >= 0.85 × the run's final best-so-far stored fitness (no
un-shifting); it is undefined (NaN) when the final value is negative.
"""
from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats as _sps

log = logging.getLogger(__name__)

N_MATERIALS = 5
MARK_THRESHOLDS = ((0.001, "***"), (0.005, "**"), (0.05, "*"))


# ---------------------------------------------------------------- best-so-far curves

def best_so_far(history: pd.DataFrame, value: str = "best_fitness") -> pd.DataFrame:
    """`history` sorted by run and generation with ``best_so_far`` = cummax of `value` per run."""
    h = history.sort_values(["run", "generation"]).copy()
    h["best_so_far"] = h.groupby("run", sort=False)[value].cummax()
    return h.reset_index(drop=True)


# ---------------------------------------------------------------- bootstrap

def _resample_weights(n: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, n) weights: how often each of n values is drawn in each resample, divided by n."""
    idx = rng.integers(0, n, size=(n_boot, n))
    w = np.zeros((n_boot, n))
    np.add.at(w, (np.arange(n_boot)[:, None], idx), 1.0)
    return w / n


def bootstrap_ci(values, n_boot: int = 1000, ci: float = 0.95, seed: int = 0):
    """Mean of `values` and its percentile-bootstrap confidence interval.

    Returns (mean, low, high). Deterministic for a given `seed`. With one value the interval
    is that value; with none, all three are NaN. NaNs in `values` are dropped.
    """
    x = np.asarray(values, dtype=float).ravel()
    x = x[~np.isnan(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    mean = float(x.mean())
    if x.size == 1:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = _resample_weights(x.size, int(n_boot), rng) @ x
    alpha = (1.0 - ci) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return mean, float(lo), float(hi)


def bootstrap_median_ci(values, n_boot: int = 1000, ci: float = 0.95, seed: int = 0):
    """Median of `values` and its percentile-bootstrap confidence interval.

    Returns (median, low, high); same conventions as `bootstrap_ci` (deterministic for a
    given `seed`; one value: the interval is that value; none: NaNs; NaNs dropped)."""
    x = np.asarray(values, dtype=float).ravel()
    x = x[~np.isnan(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    med = float(np.median(x))
    if x.size == 1:
        return med, med, med
    rng = np.random.default_rng(seed)
    meds = np.median(x[rng.integers(0, x.size, size=(int(n_boot), x.size))], axis=1)
    alpha = (1.0 - ci) / 2.0
    lo, hi = np.quantile(meds, [alpha, 1.0 - alpha])
    return med, float(lo), float(hi)


def bootstrap_curve_ci(matrix, n_boot: int = 1000, ci: float = 0.95, seed: int = 0,
                       chunk: int = 2048):
    """Per-column mean and percentile-bootstrap CI of a (runs, T) matrix, resampling runs.

    The same resamples of runs are used for every column (whole curves are resampled).
    Returns (mean, low, high), each of shape (T,).
    """
    m = np.asarray(matrix, dtype=float)
    if m.ndim != 2:
        raise ValueError(f"expected a (runs, T) matrix, got shape {m.shape}")
    n, T = m.shape
    mean = m.mean(axis=0) if n else np.full(T, np.nan)
    if n <= 1:
        return mean, mean.copy(), mean.copy()
    w = _resample_weights(n, int(n_boot), np.random.default_rng(seed))
    alpha = (1.0 - ci) / 2.0
    lo, hi = np.empty(T), np.empty(T)
    for a in range(0, T, chunk):
        b = min(T, a + chunk)
        q = np.quantile(w @ m[:, a:b], [alpha, 1.0 - alpha], axis=0)
        lo[a:b], hi[a:b] = q[0], q[1]
    return mean, lo, hi


def mean_curves(history: pd.DataFrame, by: Sequence[str] = ("setting", "group"),
                n_boot: int = 1000, ci: float = 0.95, seed: int = 0,
                value: str = "best_so_far") -> pd.DataFrame:
    """Mean best-so-far curve across runs with a bootstrap CI, per `by` group.

    Only the generations every run of a group has reached are used (a group whose runs have
    different lengths is cut to the shortest). Columns: *by, generation, mean, low, high, n_runs.
    """
    h = history if value in history.columns else best_so_far(history)
    out = []
    for key, g in h.groupby(list(by), sort=False):
        key = key if isinstance(key, tuple) else (key,)
        wide = g.pivot_table(index="run", columns="generation", values=value, aggfunc="first")
        complete = wide.columns[wide.notna().all(axis=0).to_numpy()]
        last_common = int(g.groupby("run")["generation"].max().min())
        cols = [c for c in complete if c <= last_common]
        if len(cols) < wide.shape[1]:
            log.info("%s: runs have different lengths; curve cut to generation %s", key, last_common)
        if not cols:
            continue
        mat = wide[cols].to_numpy(dtype=float)
        mean, lo, hi = bootstrap_curve_ci(mat, n_boot=n_boot, ci=ci, seed=seed)
        df = pd.DataFrame({"generation": np.asarray(cols, dtype=np.int64), "mean": mean,
                           "low": lo, "high": hi, "n_runs": mat.shape[0]})
        for name, v in zip(by, key):
            df.insert(list(by).index(name), name, v)
        out.append(df)
    cols = list(by) + ["generation", "mean", "low", "high", "n_runs"]
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame(columns=cols)


# ---------------------------------------------------------------- rank-sum test

def significance_mark(p) -> str:
    """'***' for P<0.001, '**' for P<0.005, '*' for P<0.05, else 'ns' (also for NaN)."""
    if p is None or not np.isfinite(p):
        return "ns"
    for thr, mark in MARK_THRESHOLDS:
        if p < thr:
            return mark
    return "ns"


def ranksum_test(a, b):
    """Wilcoxon rank-sum test (scipy.stats.ranksums, two-sided) of two samples.

    Returns (statistic, p_value, mark); NaN statistic and P (mark 'ns') when a sample is empty.
    NaNs are dropped.
    """
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    a, b = a[~np.isnan(a)], b[~np.isnan(b)]
    if a.size == 0 or b.size == 0:
        return float("nan"), float("nan"), "ns"
    res = _sps.ranksums(a, b)
    p = float(res.pvalue)
    return float(res.statistic), p, significance_mark(p)


def pairwise_ranksums(samples: dict, pairs: Sequence[tuple] | None = None) -> pd.DataFrame:
    """Rank-sum tests between named samples; all pairs (in the dict's order) by default.

    Columns: group_a, group_b, n_a, n_b, statistic, p_value, mark.
    """
    names = list(samples)
    pairs = list(itertools.combinations(names, 2)) if pairs is None else list(pairs)
    rows = []
    for a, b in pairs:
        if a not in samples or b not in samples:
            continue
        st, p, mark = ranksum_test(samples[a], samples[b])
        rows.append({"group_a": a, "group_b": b, "n_a": int(np.size(samples[a])),
                     "n_b": int(np.size(samples[b])), "statistic": st, "p_value": p, "mark": mark})
    return pd.DataFrame(rows, columns=["group_a", "group_b", "n_a", "n_b", "statistic", "p_value", "mark"])


# ---------------------------------------------------------------- time to 85 %

def generations_to_fraction(generations, curve, fraction: float = 0.85) -> float:
    """First generation at which the best-so-far of `curve` reaches `fraction` × its final value.

    `curve` is a run's per-generation best fitness (stored, shifted fitness); its running
    maximum is used, so a non-monotone input is fine. NaN when empty or the final best-so-far
    is negative (the threshold would exceed it).
    """
    g = np.asarray(generations)
    y = np.asarray(curve, dtype=float)
    if y.size == 0 or g.size != y.size:
        if g.size != y.size:
            raise ValueError(f"generations ({g.size}) and curve ({y.size}) differ in length")
        return float("nan")
    order = np.argsort(g, kind="stable")
    g, y = g[order], np.maximum.accumulate(np.where(np.isnan(y), -np.inf, y[order]))
    final = y[-1]
    if not np.isfinite(final) or final < 0:
        return float("nan")
    hit = np.flatnonzero(y >= fraction * final)
    return float(g[hit[0]])


def generations_to_85(history: pd.DataFrame, fraction: float = 0.85) -> pd.DataFrame:
    """Per run: generations needed to reach `fraction` of its final best-so-far fitness.

    Columns: run, setting, group, seed, final_fitness, threshold, generation_to_85.
    """
    rows = []
    for run, g in history.sort_values(["run", "generation"]).groupby("run", sort=False):
        final = float(g["best_fitness"].max())
        rows.append({
            "run": run, "setting": g["setting"].iloc[0], "group": g["group"].iloc[0],
            "seed": g["seed"].iloc[0], "final_fitness": final, "threshold": fraction * final,
            "generation_to_85": generations_to_fraction(g["generation"].to_numpy(),
                                                        g["best_fitness"].to_numpy(), fraction),
        })
    return pd.DataFrame(rows, columns=["run", "setting", "group", "seed", "final_fitness",
                                       "threshold", "generation_to_85"])


DIVERSITY_COLLAPSE_COLUMNS = ["run", "setting", "group", "seed", "initial", "final", "collapse_generation",
                              "collapse_rank_value", "last_generation"]


def diversity_collapse(history: pd.DataFrame, column: str = "mean_hamming", fraction: float = 0.5) -> pd.DataFrame:
    """Per run: when its population's bodies collapse.

    ``initial`` / ``final``: the diversity `column` at the run's first and last recorded
    generation (rows where it is NaN -- generations run before diversity was tracked -- are
    skipped; a run with none is left out); ``collapse_generation``: the first generation at
    which the column is at or below `fraction` x ``initial`` (NaN when it never is, or when
    ``initial`` is not positive); ``collapse_rank_value``: the same with "never" as
    ``last_generation`` + 1, later than any collapse the run could have shown, so that
    rank tests can compare groups in which some runs never collapsed.

    Columns: DIVERSITY_COLLAPSE_COLUMNS.
    """
    if not 0 < fraction < 1:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    rows = []
    if column in history.columns:
        h = history[history[column].notna()].sort_values(["run", "generation"])
        for run, g in h.groupby("run", sort=False):
            gen, y = g["generation"].to_numpy(), g[column].to_numpy(dtype=float)
            initial, last = float(y[0]), int(gen[-1])
            hit = np.flatnonzero(y <= fraction * initial) if initial > 0 else np.array([], dtype=int)
            collapse = float(gen[hit[0]]) if hit.size else float("nan")
            rows.append({"run": run, "setting": g["setting"].iloc[0], "group": g["group"].iloc[0],
                         "seed": g["seed"].iloc[0], "initial": initial, "final": float(y[-1]),
                         "collapse_generation": collapse,
                         "collapse_rank_value": collapse if hit.size else float(last + 1),
                         "last_generation": last})
    return pd.DataFrame(rows, columns=DIVERSITY_COLLAPSE_COLUMNS)


# ---------------------------------------------------------------- t-SNE of bodies

def one_hot_bodies(bodies, n_materials: int = N_MATERIALS) -> np.ndarray:
    """(n, s*s*n_materials) float array: each body's cells one-hot encoded, then flattened."""
    arr = np.stack([np.asarray(b, dtype=np.int64) for b in bodies]) if len(bodies) else np.zeros((0, 0, 0), int)
    if arr.size and (arr.min() < 0 or arr.max() >= n_materials):
        raise ValueError(f"body material codes must be in 0..{n_materials - 1}")
    return np.eye(n_materials)[arr].reshape(len(arr), -1)


def default_perplexity(n: int) -> float:
    """Perplexity for n points: sklearn's default 30, lowered to (n - 1) / 3 but at least 1."""
    return float(min(30.0, max(1.0, (n - 1) / 3.0)))


def tsne_embedding(features, seed: int = 0, perplexity: float | None = None) -> np.ndarray:
    """2-D t-SNE (sklearn, seeded, PCA init; exact method up to 500 points) of `features`
    (n, d); perplexity adapted to n (`default_perplexity`).

    n = 0 gives a (0, 2) array; one point, or all points identical, map to the origin.
    """
    from sklearn.manifold import TSNE

    X = np.asarray(features, dtype=float)
    n = len(X)
    if n == 0:
        return np.zeros((0, 2))
    if n == 1 or len(np.unique(X, axis=0)) == 1:  # identical points (t-SNE would divide by 0)
        return np.zeros((n, 2))
    perp = default_perplexity(n) if perplexity is None else float(perplexity)
    init = "pca" if X.shape[1] >= 2 else "random"
    method = "exact" if n <= 500 else "barnes_hut"  # exact is faster and better for few points
    emb = TSNE(n_components=2, perplexity=perp, random_state=seed, init=init,
               learning_rate="auto", method=method).fit_transform(X)
    return np.asarray(emb, dtype=float)


def mean_pairwise_distance(points) -> float:
    """Mean Euclidean distance over all pairs of `points` (n, d); NaN for fewer than 2."""
    from scipy.spatial.distance import pdist

    p = np.asarray(points, dtype=float)
    return float(pdist(p).mean()) if len(p) >= 2 else float("nan")


def intra_cluster_distances(embedding, labels) -> dict:
    """{label: mean pairwise distance between the points of that label} (insertion order)."""
    emb = np.asarray(embedding, dtype=float)
    labels = np.asarray(labels)
    return {lab: mean_pairwise_distance(emb[labels == lab]) for lab in dict.fromkeys(labels.tolist())}


def tsne_bodies(runs: pd.DataFrame, groups: Sequence[str] | None = None, seed: int = 0,
                perplexity: float | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """t-SNE of champion bodies, one embedding per setting (all its groups together).

    `groups`: which groups to include (default: the co-optimisation groups present).
    Returns (points, distances): points has run, setting, group, seed, x, y; distances has
    setting, group, n, intra_distance (mean pairwise distance in that setting's embedding).
    """
    from .runs import COOPT_GROUPS, order_groups, order_settings

    r = runs[runs["champion_body"].notna()]
    groups = [g for g in (COOPT_GROUPS if groups is None else groups)]
    r = r[r["group"].isin(groups)]
    pts, dists = [], []
    for setting in order_settings(r["setting"].unique()):
        s = r[r["setting"] == setting]
        shapes = {np.asarray(b).shape for b in s["champion_body"]}
        if len(shapes) != 1:
            log.warning("%s: champion bodies have different shapes %s; t-SNE skipped", setting, shapes)
            continue
        emb = tsne_embedding(one_hot_bodies(list(s["champion_body"])), seed=seed, perplexity=perplexity)
        p = s[["run", "setting", "group", "seed"]].copy()
        p["x"], p["y"] = emb[:, 0], emb[:, 1]
        pts.append(p)
        d = intra_cluster_distances(emb, s["group"].to_numpy())
        for gname in order_groups(d):
            dists.append({"setting": setting, "group": gname, "n": int((s["group"] == gname).sum()),
                          "intra_distance": d[gname]})
    points = pd.concat(pts, ignore_index=True) if pts else pd.DataFrame(
        columns=["run", "setting", "group", "seed", "x", "y"])
    return points, pd.DataFrame(dists, columns=["setting", "group", "n", "intra_distance"])


__all__ = [
    "best_so_far", "bootstrap_ci", "bootstrap_median_ci", "bootstrap_curve_ci", "mean_curves", "significance_mark",
    "ranksum_test", "pairwise_ranksums", "generations_to_fraction", "generations_to_85",
    "diversity_collapse", "DIVERSITY_COLLAPSE_COLUMNS",
    "one_hot_bodies", "default_perplexity", "tsne_embedding", "mean_pairwise_distance",
    "intra_cluster_distances", "tsne_bodies", "MARK_THRESHOLDS",
]
