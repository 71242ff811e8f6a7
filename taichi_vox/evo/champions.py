"""Finding finished runs and reusing their champions: retraining and cross-evaluation."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd
import torch

from .config import EvolutionConfig
from .storage import run_dirs_below


@dataclass(frozen=True)
class ChampionRecord:
    """One run's champion together with the run's settings."""

    run_dir: Path
    env: str
    size: int
    controller: str
    mode: str
    seed: int
    body: np.ndarray
    fitness: float
    generation: int
    source: str

    @property
    def setting(self) -> str:
        return f"{self.env}{self.size}-{self.controller}"

    def weights(self) -> torch.Tensor:
        path = self.run_dir / "champion.pt"
        if not path.exists():
            return torch.zeros(0, dtype=torch.float64)
        return torch.load(path, weights_only=True).reshape(-1)


def find_run_dirs(paths: Sequence) -> list[Path]:
    """Every directory at or below `paths` holding a run (config.json + champion.json)."""
    found: list[Path] = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FileNotFoundError(f"no such directory: {p}")
        found += [d for d in run_dirs_below(p, "champion.json") if d not in found]
    return found


def load_champion(run_dir) -> ChampionRecord:
    run_dir = Path(run_dir)
    try:
        cfg = json.loads((run_dir / "config.json").read_text())
        champ = json.loads((run_dir / "champion.json").read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read the champion of {run_dir}: {exc}") from exc
    return ChampionRecord(
        run_dir=run_dir, env=cfg["env"], size=int(cfg["size"]), controller=cfg["controller"],
        mode=cfg.get("mode", "coopt"), seed=int(cfg["seed"]), body=np.asarray(champ["body"], dtype=np.int64),
        fitness=float(champ["fitness"]), generation=int(champ["generation"]), source=cfg.get("source", ""),
    )


def load_champions(paths: Sequence, mode: str | None = "coopt") -> list[ChampionRecord]:
    """Champions of every run under `paths` (only co-optimisation runs by default)."""
    records = [load_champion(d) for d in find_run_dirs(paths)]
    if mode is not None:
        records = [r for r in records if r.mode == mode]
    if not records:
        raise ValueError(f"no {'' if mode is None else mode + ' '}champions found under "
                         + ", ".join(str(p) for p in paths))
    return records


def group_by_setting(records: Sequence[ChampionRecord]) -> dict[str, list[ChampionRecord]]:
    groups: dict[str, list[ChampionRecord]] = {}
    for r in sorted(records, key=lambda r: (r.setting, r.seed)):
        groups.setdefault(r.setting, []).append(r)
    return groups


def retrain_plans(records: Sequence[ChampionRecord], out, generations: int, controller: str = "modular",
                  **config_kw) -> list[tuple[EvolutionConfig, list[Path], list[np.ndarray]]]:
    """One retrain experiment per source setting: configs, run dirs and the frozen bodies.

    Run dirs are OUT/{source setting}-retrain-{controller}/seed{k}, so retraining fixed and
    modular champions of the same env and size never collide.
    """
    plans = []
    for setting, recs in group_by_setting(records).items():
        first = recs[0]
        seeds = tuple(r.seed for r in recs)
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"champions of {setting} come from repeated seeds {list(seeds)}: "
                             "pass one experiment's output at a time")
        cfg = EvolutionConfig(env=first.env, size=first.size, controller=controller, generations=generations,
                              seeds=seeds, mode="retrain", source=setting, **config_kw)
        dirs = [Path(out) / f"{setting}-retrain-{controller}" / f"seed{s}" for s in seeds]
        plans.append((cfg, dirs, [r.body for r in recs]))
    return plans


def cross_evaluate(records: Sequence[ChampionRecord], controller: str = "fixed",
                   evaluate: Callable | None = None, **eval_kw) -> pd.DataFrame:
    """Score every champion's body under `controller` (one batched call per env).

    A learnable `controller` reuses the champion's own weights, so it applies only to
    champions evolved with that controller.
    """
    if evaluate is None:
        from ..evaluation import evaluate
    rows = []
    for env in sorted({r.env for r in records}):
        recs = [r for r in records if r.env == env]
        kw = dict(eval_kw)
        if controller != "fixed":
            bad = [str(r.run_dir) for r in recs if r.controller != controller]
            if bad:
                raise ValueError(f"controller {controller!r} needs champions evolved with it; "
                                 f"these were not: {', '.join(bad[:3])}")
            kw["weights"] = torch.stack([r.weights() for r in recs])
        res = evaluate([r.body for r in recs], env=env, controller=controller, **kw)
        for r, f in zip(recs, np.asarray(res.fitness)):
            rows.append(dict(setting=f"{'W' if r.env == 'walker' else 'B'}{r.size}", env=r.env, size=r.size,
                             run_controller=r.controller, seed=r.seed, run_dir=str(r.run_dir),
                             evolved_fitness=r.fitness, controller=controller, fitness=float(f)))
    return pd.DataFrame(rows)
