"""What the strategy tests share: a run's Variation on the fake controller spec, and hand-made populations."""
import numpy as np
import torch

from taichi_vox.evo import EvolutionConfig
from taichi_vox.evo.strategies.base import Population, Variation


def config(**kw) -> EvolutionConfig:
    base = dict(env="walker", size=5, controller="modular", generations=10, seeds=(1,), population=4, arch="cpu")
    base.update(kw)
    return EvolutionConfig(**base)


def variation(cfg, spec, seed: int = 0, frozen=None) -> Variation:
    gen = torch.Generator().manual_seed(seed)
    return Variation(cfg, spec, frozen, np.random.Generator(np.random.PCG64(seed)), gen)


def body(n_filled: int, n_actuators: int, size: int = 5) -> np.ndarray:
    """A connected body: the first n_filled cells of the bottom rows (row by row), the first
    n_actuators of them actuators (3), the rest soft (2)."""
    b = np.zeros((size, size), dtype=np.int64)
    cells = [(r, c) for r in range(size - 1, -1, -1) for c in range(size)][:n_filled]
    for k, (r, c) in enumerate(cells):
        b[r, c] = 3 if k < n_actuators else 2
    return b


def population(bodies, fitness, ages, ids, n_params: int = 6) -> Population:
    n = len(bodies)
    w = torch.arange(n * n_params, dtype=torch.float64).reshape(n, n_params) / 10
    return Population(np.stack(bodies).astype(np.int64), w, np.asarray(fitness, dtype=np.float64),
                      np.asarray(ages, dtype=np.int64), np.asarray(ids, dtype=np.int64))
