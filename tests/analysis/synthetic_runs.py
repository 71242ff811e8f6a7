"""Synthetic run directories in the `taichi_vox.evo` storage format, written through `RunDir`.

`write_synthetic_runs` writes config.json, history.parquet, champion.json and champion.pt
for co-optimisation runs (fixed: higher, faster-rising curves and near-identical champion
bodies; modular: lower, slower curves and random bodies) and, optionally, retrain runs that
freeze the co-optimisation champions' bodies. Nothing is simulated.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from taichi_vox.evo.storage import Champion, RunDir

_TEMPLATE = np.array([[4, 0, 0, 0, 4],
                      [4, 0, 0, 0, 4],
                      [3, 3, 3, 3, 3]])


def _template_body(size: int) -> np.ndarray:
    b = np.zeros((size, size), dtype=np.int64)
    b[size - 3:, :5] = _TEMPLATE
    return b


def _random_body(size: int, rng: np.random.Generator) -> np.ndarray:
    b = rng.integers(0, 5, size=(size, size))
    b[-1, :] = rng.integers(1, 5, size=size)  # a filled bottom row
    b[:, 0] = np.where(b[:, 0] == 0, 1, b[:, 0])
    return b.astype(np.int64)


def _curve(G: int, final: float, tau: float, rng: np.random.Generator) -> np.ndarray:
    g = np.arange(G + 1)
    smooth = 5.0 + (final - 5.0) * (1 - np.exp(-g / tau))
    noisy = smooth + rng.normal(0, 0.05 * abs(final - 5.0) + 1e-3, size=G + 1)
    return np.maximum.accumulate(noisy)


def _diversity(G: int, tau: float, rng: np.random.Generator, ages: np.ndarray) -> dict:
    """Diversity columns that decay from a random population's toward one body with time scale tau."""
    decay = np.exp(-np.arange(G + 1) / max(tau, 1e-9))
    return {
        "mean_hamming": np.clip(0.02 + 0.6 * decay + rng.normal(0, 0.01, G + 1), 0, 1),
        "distinct_bodies": np.round(1 + 15 * decay).astype(np.float64),
        "material_entropy": np.clip(0.05 + 1.8 * decay + rng.normal(0, 0.02, G + 1), 0, None),
        "oldest_front_age": ages.astype(np.float64),
    }


def _write_run(run_dir: Path, config: dict, best: np.ndarray, body: np.ndarray, n_params: int,
               rng: np.random.Generator, champion: bool = True, diversity: bool = True) -> None:
    rd = RunDir(run_dir)
    G = len(best) - 1
    rd.write_config(config)
    history = {
        "generation": np.arange(G + 1, dtype=np.int64),
        "best_fitness": best.astype(np.float64),
        "median_fitness": (best - np.abs(rng.normal(0.3, 0.1, G + 1))).astype(np.float64),
        "best_age": rng.integers(0, 50, G + 1).astype(np.int64),
        "best_id": np.arange(G + 1, dtype=np.int64) * 17,
        "evaluations": (np.arange(G + 1, dtype=np.int64) * 17 + 16),
        "wall_time": np.cumsum(np.full(G + 1, 0.5)).astype(np.float64),
    }
    if diversity:  # fixed-controller populations collapse sooner; own stream: `rng` draws as before
        own = np.random.default_rng([int(config["seed"]), G, len(config["mode"]), n_params])
        tau = G / (8 if config["controller"] == "fixed" else 2)
        history.update(_diversity(G, tau, own, history["best_age"]))
    rd.write_history(history)
    if champion:
        g = int(np.argmax(best))
        rd.write_champion(Champion(body, torch.zeros(n_params, dtype=torch.float64), float(best.max()), g, g * 17),
                          {"seed": config["seed"]})


def _config(env, size, controller, seed, G, mode="coopt", body=None, population=16):
    return {"env": env, "size": size, "controller": controller, "seed": seed, "generations": G,
            "population": population, "checkpoint_every": 50, "arch": "cpu", "precision": "f64",
            "mode": mode, "steps": 500, "mutation_rate": 0.1, "weight_sigma": 0.1,
            "body": None if body is None else np.asarray(body).tolist(),
            "n_params": 0 if controller == "fixed" else 2401, "taichi_vox_version": "0.1.0", "format": 1}


def write_synthetic_runs(root, *, settings=(("walker", 5), ("bridge", 5)), seeds=(1, 2, 3, 4, 5, 6),
                         generations: int = 60, retrain: bool = True, retrain_generations: int | None = None,
                         source_key: bool = False, fixed_on_modular: bool = False, seed: int = 0,
                         diversity: bool = True) -> list[Path]:
    """Write synthetic runs under `root`/<env><size>-<controller>[-retrain-<src>]/seed<k>.

    source_key=True stores 'source_controller' in retrain configs (otherwise the analysis has
    to infer it from the frozen body). fixed_on_modular adds runs of the fixed controller on
    the modular champions' bodies (mode 'evaluate', one generation). Every history has the
    diversity columns unless diversity=False (a run written before diversity tracking).
    Returns the run dirs.
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    G = int(generations)
    RG = int(retrain_generations or max(1, G // 2))
    dirs = []
    for env, size in settings:
        champs = {}
        for controller, final, tau in (("fixed", 9.0, G / 12), ("modular", 7.0, G / 3)):
            for s in seeds:
                best = _curve(G, final + rng.normal(0, 0.3), tau, rng)
                if controller == "fixed":
                    body = _template_body(size)
                    if rng.random() < 0.5:
                        body[0, size - 1] = 2
                else:
                    body = _random_body(size, rng)
                champs[(controller, s)] = body
                d = root / f"{env}{size}-{controller}" / f"seed{s}"
                _write_run(d, _config(env, size, controller, s, G), best, body,
                           0 if controller == "fixed" else 2401, rng, diversity=diversity)
                dirs.append(d)
        if retrain:
            for src, final in (("modular", 7.0), ("fixed", 8.5)):
                for s in seeds:
                    body = champs[(src, s)]
                    cfg = _config(env, size, "modular", s, RG, mode="retrain", body=body)
                    if source_key:
                        cfg["source_controller"] = src
                    d = root / f"{env}{size}-modular-retrain-{src}" / f"seed{s}"
                    _write_run(d, cfg, _curve(RG, final + rng.normal(0, 0.3), RG / 4, rng), body, 2401, rng,
                               diversity=diversity)
                    dirs.append(d)
        if fixed_on_modular:
            for s in seeds:
                body = champs[("modular", s)]
                cfg = _config(env, size, "fixed", s, 1, mode="evaluate", body=body)
                cfg["source_controller"] = "modular"
                d = root / f"{env}{size}-fixed-on-modular" / f"seed{s}"
                _write_run(d, cfg, _curve(1, 6.0 + rng.normal(0, 0.3), 1.0, rng), body, 0, rng,
                           diversity=diversity)
                dirs.append(d)
    return dirs


__all__ = ["write_synthetic_runs"]
