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
              champion=True) -> Path:
    """One run directory: config.json, history.parquet, champion.json, champion.pt."""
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
    rd.write_history({
        "generation": np.arange(G, dtype=np.int64), "best_fitness": best,
        "median_fitness": best - 1.0, "best_age": np.zeros(G, dtype=np.int64),
        "best_id": np.arange(G, dtype=np.int64), "evaluations": np.arange(G, dtype=np.int64) * 17 + 16,
        "wall_time": np.arange(G, dtype=float),
    })
    if champion:
        rd.write_champion(Champion(np.asarray(body), torch.zeros(0, dtype=torch.float64), float(best.max()),
                                   int(best.argmax()), 3), {"seed": seed})
    return rd.path
