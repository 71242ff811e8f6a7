"""Helpers for the analysis tests: fake run directories in the taichi_vox.evo storage format."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch


BODY_A = np.array([[0, 0, 0], [4, 0, 4], [3, 3, 3]])
BODY_B = np.array([[1, 1, 0], [2, 3, 0], [3, 4, 4]])


def write_run(run_dir: Path, *, env="walker", size=3, controller="fixed", seed=1, mode="coopt",
              best=(5.0, 5.5, 6.0, 6.0, 7.0), body=BODY_A, frozen=None, extra_config=None,
              champion=True) -> Path:
    """One run directory: config.json, history.parquet, champion.json, champion.pt."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    best = np.asarray(best, dtype=float)
    G = len(best)
    cfg = {"env": env, "size": size, "controller": controller, "seed": seed, "mode": mode,
           "generations": G - 1, "population": 16, "checkpoint_every": 50, "arch": "cpu",
           "precision": "f64", "steps": 500, "mutation_rate": 0.1, "weight_sigma": 0.1,
           "body": None if frozen is None else np.asarray(frozen).tolist(), "n_params": 0,
           "taichi_vox_version": "0.1.0", "format": 1}
    cfg.update(extra_config or {})
    (run_dir / "config.json").write_text(json.dumps(cfg))
    pd.DataFrame({
        "generation": np.arange(G, dtype=np.int64), "best_fitness": best,
        "median_fitness": best - 1.0, "best_age": np.zeros(G, dtype=np.int64),
        "best_id": np.arange(G, dtype=np.int64), "evaluations": np.arange(G, dtype=np.int64) * 17 + 16,
        "wall_time": np.arange(G, dtype=float),
    }).to_parquet(run_dir / "history.parquet", index=False)
    if champion:
        (run_dir / "champion.json").write_text(json.dumps({
            "body": np.asarray(body).tolist(), "fitness": float(best.max()),
            "generation": int(best.argmax()), "id": 3, "seed": seed}))
        torch.save(torch.zeros(0, dtype=torch.float64), run_dir / "champion.pt")
    return run_dir
