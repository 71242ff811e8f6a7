"""Helpers for the analysis tests: fake run directories, written through `RunDir`."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from taichi_vox.evo.storage import Champion, RunDir


BODY_A = np.array([[0, 0, 0], [4, 0, 4], [3, 3, 3]])
BODY_B = np.array([[1, 1, 0], [2, 3, 0], [3, 4, 4]])


def write_run(run_dir: Path, *, env="walker", size=3, controller="fixed", seed=1, mode="coopt",
              best=(5.0, 5.5, 6.0, 6.0, 7.0), body=BODY_A, frozen=None, extra_config=None,
              champion=True, diversity=None) -> Path:
    """One run directory: config.json, history.parquet, champion.json, champion.pt.

    diversity: the diversity columns' values (a dict of column -> per-generation values),
    False to write none (a run from before diversity tracking), None for a steady decline."""
    rd = RunDir(run_dir)
    best = np.asarray(best, dtype=float)
    G = len(best)
    cfg = {"env": env, "size": size, "controller": controller, "seed": seed, "mode": mode,
           "generations": G - 1, "population": 16, "checkpoint_every": 50, "arch": "cpu",
           "precision": "f64", "steps": 500, "mutation_rate": 0.1, "weight_sigma": 0.1,
           "body": None if frozen is None else np.asarray(frozen).tolist(), "n_params": 0,
           "taichi_vox_version": "0.1.0", "format": 1}
    cfg.update(extra_config or {})
    rd.write_config(cfg)
    history = {
        "generation": np.arange(G, dtype=np.int64), "best_fitness": best,
        "median_fitness": best - 1.0, "best_age": np.zeros(G, dtype=np.int64),
        "best_id": np.arange(G, dtype=np.int64), "evaluations": np.arange(G, dtype=np.int64) * 17 + 16,
        "wall_time": np.arange(G, dtype=float),
    }
    if diversity is None:
        frac = 1.0 - np.arange(G) / max(G, 1)
        diversity = {"mean_hamming": 0.5 * frac, "distinct_bodies": np.ceil(16 * frac),
                     "material_entropy": 1.5 * frac, "oldest_front_age": np.zeros(G)}
    if diversity is not False:
        history.update(diversity)
    rd.write_history(history)
    if champion:
        rd.write_champion(Champion(np.asarray(body), torch.zeros(0, dtype=torch.float64), float(best.max()),
                                   int(best.argmax()), 3), {"seed": seed})
    return rd.path
