"""Morphological diversity of one AFPO population, as small pure functions on arrays.

`bodies` is the population's body stack as `taichi_vox.evo` holds it: an int array of shape
(P, H, W), every body the same H x W bounding box (s x s for setting size s), empty cells 0,
and every body already shifted to the bottom-left of its box by `genome.mutate_body` (so a
translated copy of a body is the same matrix and counts as the same body). Cells are compared
material by material: two bodies differ at a cell when their material codes there differ
(rigid vs soft counts as a difference, as does empty vs filled).

The history row of generation g (`taichi_vox.evo.afpo`) records these four numbers for the P
survivors of generation g, after their ages were increased (see `storage.DIVERSITY_COLUMNS`):

  mean_hamming      `mean_pairwise_hamming`: mean over the P(P-1)/2 unordered pairs of
                    individuals of the fraction of the H*W cells where the two bodies differ;
                    0 = all bodies identical, 1 = every pair differs at every cell.
  distinct_bodies   `distinct_bodies`: number of different body matrices, 1..P.
  material_entropy  `material_entropy`: mean over the H*W cells of the Shannon entropy (bits)
                    of the material distribution at that cell across the P bodies;
                    0 = identical bodies, at most log2(min(5, P)) (2.32 bits for 5 materials).
  oldest_front_age  `oldest_front_age`: largest age among the members of Pareto level 0 of
                    the population (objectives: maximise fitness, minimise age).
"""
from __future__ import annotations

import numpy as np

from .. import portable_math

from .selection import pareto_levels


def body_stack(bodies) -> np.ndarray:
    """`bodies` as an int64 (P, H, W) array, P >= 1; ValueError for any other shape."""
    b = np.asarray(bodies)
    if b.ndim != 3 or b.shape[0] < 1 or b.shape[1] < 1 or b.shape[2] < 1:
        raise ValueError(f"bodies must be a (P, H, W) stack of equal-size body matrices with P >= 1, "
                         f"got shape {b.shape}")
    return b.astype(np.int64, copy=False)


def pairwise_hamming(bodies) -> np.ndarray:
    """(P, P) matrix: D[i, j] = number of cells where bodies i and j hold different materials."""
    b = body_stack(bodies)
    flat = b.reshape(b.shape[0], -1)
    return (flat[:, None, :] != flat[None, :, :]).sum(axis=2)


def mean_pairwise_hamming(bodies) -> float:
    """Mean normalised Hamming distance over unordered pairs of individuals.

        d(i, j) = #{cells c : body_i[c] != body_j[c]} / (H * W)
        mean_hamming = 2 / (P (P - 1)) * sum_{i < j} d(i, j)

    Pairs are pairs of individuals, not of distinct bodies, so duplicates pull the mean toward 0.
    A population of one body has no pair and no diversity: 0.0.
    """
    b = body_stack(bodies)
    P, n_cells = b.shape[0], b.shape[1] * b.shape[2]
    if P < 2:
        return 0.0
    upper = np.triu_indices(P, k=1)
    return float(pairwise_hamming(b)[upper].mean() / n_cells)


def distinct_bodies(bodies) -> int:
    """Number of different body matrices in the population (exact equality of every cell)."""
    b = body_stack(bodies)
    return int(len(np.unique(b.reshape(len(b), -1), axis=0)))


def cell_entropy(bodies) -> np.ndarray:
    """(H, W) Shannon entropy in bits of each cell's material distribution over the population.

        p_c(m) = #{i : body_i[c] == m} / P
        H_c = - sum_m p_c(m) log2 p_c(m)        (0 log 0 = 0)
    """
    b = body_stack(bodies)
    P = b.shape[0]
    materials = np.unique(b)
    p = np.stack([(b == m).sum(axis=0) for m in materials]) / P  # (n_materials present, H, W)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * portable_math.log2(p), 0.0)
    return -terms.sum(axis=0) + 0.0  # + 0.0 turns -0.0 into 0.0


def material_entropy(bodies) -> float:
    """Mean of `cell_entropy` over all H * W cells of the box, in bits (cells empty in every
    body count, with entropy 0). 0 for identical bodies; at most log2(min(5, P))."""
    return float(cell_entropy(bodies).mean())


def oldest_front_age(fitness, ages, ids) -> int:
    """Largest age on Pareto level 0 (`selection.pareto_levels`: maximise fitness, minimise age,
    ties in both broken toward the higher id).

    On a fitness-age front the oldest member is always the fittest (an older, less fit member
    would be dominated by the fittest one), so with AFPO's tie rules this equals the age of
    `selection.best_order(...)[0]`, i.e. the history's `best_age`: the number of generations the
    lineage that leads the population has survived.
    """
    a = np.asarray(ages, dtype=np.int64)
    front = pareto_levels(fitness, a, ids)[0]
    return int(a[front].max())


def population_diversity(bodies, fitness, ages, ids) -> dict:
    """The four diversity numbers of a population, keyed by their history column names."""
    return {
        "mean_hamming": mean_pairwise_hamming(bodies),
        "distinct_bodies": distinct_bodies(bodies),
        "material_entropy": material_entropy(bodies),
        "oldest_front_age": oldest_front_age(fitness, ages, ids),
    }


__all__ = ["body_stack", "pairwise_hamming", "mean_pairwise_hamming", "distinct_bodies", "cell_entropy",
           "material_entropy", "oldest_front_age", "population_diversity"]
