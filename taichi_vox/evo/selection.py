"""AFPO survivor selection as pure functions on arrays.

Objectives: maximise fitness, minimise age. B dominates A when B is at least as good in both
and better in one; when A and B tie in both, the newer one (higher id) dominates the older.
Survivors are filled Pareto level by level (level 0 = non-dominated). The first level that does
not fit whole contributes its best-sorted member (highest fitness) and then the remaining slots
are drawn from the rest of that level by rank-biased logarithmic sampling:

    members of the level sorted best first (fitness desc, then age asc, then id desc) get
    ranks r = 0, 1, ..., n-1; rank 0 is taken; the other slots are drawn one at a time,
    without replacement, among ranks 1..n-1 with probability proportional to

        w(r) = 1 / ln(r + 2)

    (the logarithmic rank discount; the base of the logarithm cancels out on normalisation).
    Each draw uses one `rng.random()` value u and picks the first remaining member whose
    cumulative weight exceeds u * (total remaining weight).
"""
from __future__ import annotations

import numpy as np

from .. import portable_math


def rank_weight(rank) -> np.ndarray:
    """Sampling weight of a member of rank `rank` (0 = best) within a Pareto level."""
    # the logarithm from IEEE basic operations: numpy's own follows the CPU's SIMD width
    return 1.0 / portable_math.log(np.asarray(rank, dtype=np.float64) + 2.0)


def _as_arrays(fitness, age, ids):
    f = np.asarray(fitness, dtype=np.float64)
    a = np.asarray(age, dtype=np.int64)
    i = np.asarray(ids, dtype=np.int64)
    if not (f.ndim == a.ndim == i.ndim == 1 and len(f) == len(a) == len(i)):
        raise ValueError("fitness, age and ids must be 1-D arrays of the same length")
    if np.isnan(f).any():
        raise ValueError("fitness contains NaN")
    if len(np.unique(i)) != len(i):
        raise ValueError("ids must be distinct")
    return f, a, i


def dominance_matrix(fitness, age, ids) -> np.ndarray:
    """D[b, a] is True when individual b dominates individual a."""
    f, a, i = _as_arrays(fitness, age, ids)
    fb, fa = f[:, None], f[None, :]
    ab, aa = a[:, None], a[None, :]
    weakly = (fb >= fa) & (ab <= aa)
    strictly = (fb > fa) | (ab < aa)
    tie = (fb == fa) & (ab == aa) & (i[:, None] > i[None, :])
    return (weakly & strictly) | tie


def best_order(fitness, age, ids, members=None) -> np.ndarray:
    """Indices (of `members`, default all) sorted best first: fitness desc, age asc, id desc."""
    f, a, i = _as_arrays(fitness, age, ids)
    m = np.arange(len(f)) if members is None else np.asarray(members, dtype=np.int64)
    order = np.lexsort((-i[m], a[m], -f[m]))
    return m[order]


def pareto_levels(fitness, age, ids) -> list[np.ndarray]:
    """Pareto levels, level 0 first; each level's indices sorted best first."""
    f, a, i = _as_arrays(fitness, age, ids)
    dom = dominance_matrix(f, a, i)
    remaining = np.ones(len(f), dtype=bool)
    levels = []
    while remaining.any():
        sub = dom[np.ix_(remaining, remaining)]
        idx = np.nonzero(remaining)[0]
        front = idx[~sub.any(axis=0)]
        levels.append(best_order(f, a, i, front))
        remaining[front] = False
    return levels


def sample_by_rank(n_members: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """k distinct ranks among 1..n_members-1, drawn one by one with weights 1/ln(rank+2)."""
    if not 0 <= k <= n_members - 1:
        raise ValueError(f"cannot draw {k} of {n_members - 1} ranks")
    ranks = list(range(1, n_members))
    weights = list(rank_weight(ranks))
    out = []
    for _ in range(k):
        cum = np.cumsum(weights)
        u = rng.random() * cum[-1]
        j = int(np.searchsorted(cum, u, side="right"))
        j = min(j, len(ranks) - 1)
        out.append(ranks.pop(j))
        weights.pop(j)
    return np.asarray(out, dtype=np.int64)


def afpo_select(fitness, age, ids, n_survivors: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of the `n_survivors` AFPO survivors (see module docstring).

    Order: whole levels in level order, each best first; then the partially fitting level's
    best member followed by its sampled members in draw order. `rng` is used only when a
    level has to be split.
    """
    f, a, i = _as_arrays(fitness, age, ids)
    if not 0 <= n_survivors <= len(f):
        raise ValueError(f"cannot select {n_survivors} survivors from {len(f)} individuals")
    chosen: list[int] = []
    for level in pareto_levels(f, a, i):
        room = n_survivors - len(chosen)
        if room == 0:
            break
        if len(level) <= room:
            chosen.extend(int(x) for x in level)
            continue
        chosen.append(int(level[0]))
        ranks = sample_by_rank(len(level), room - 1, rng)
        chosen.extend(int(level[r]) for r in ranks)
        break
    return np.asarray(chosen, dtype=np.int64)
