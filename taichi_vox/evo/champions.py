"""Finding finished runs and reusing their champions: retraining and cross-evaluation."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd
import torch

from ..controllers.constants import LEARNABLE_CONTROLLERS
from .config import NEWER_KEY_DEFAULTS, EvolutionConfig, check_env, check_size_fits, unregistered_task
from .settings import canonical_env, experiment_name, retrain_experiment_name, setting_name
from .storage import RunDir, RunDirError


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
    weights: torch.Tensor  # 1-D; shape (0,) for the fixed controller
    fitness: float
    generation: int
    source: str
    algorithm: str = "afpo"  # the search strategy of the run (config.json's; runs without it: afpo)

    @property
    def setting(self) -> str:
        """'W5' (see `settings`)."""
        return setting_name(self.env, self.size)

    @property
    def experiment(self) -> str:
        """'walker5-fixed' (or 'walker5-fixed-map-elites'): the experiment this champion's run belongs to."""
        return experiment_name(self.env, self.size, self.controller, self.mode, self.algorithm)


def find_run_dirs(paths: Sequence) -> list[Path]:
    """Every directory at or below `paths` holding a run (config.json + champion.json)."""
    found: list[Path] = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FileNotFoundError(f"no such directory: {p}")
        found += [d.path for d in RunDir.below(p, RunDir.CHAMPION) if d.path not in found]
    return found


def load_champion(run_dir) -> ChampionRecord:
    """The champion of one run (RunDirError, naming the file, when a file is missing or damaged;
    ValueError for a run of a registered task this process has not registered)."""
    rd = RunDir(run_dir)
    cfg = rd.read_config()
    champ = rd.read_champion()
    try:
        env, size, controller, seed = str(cfg["env"]), int(cfg["size"]), str(cfg["controller"]), int(cfg["seed"])
    except (KeyError, TypeError, ValueError) as exc:
        raise RunDirError(f"corrupt file {rd.file(RunDir.CONFIG)}: missing or bad field {exc}") from exc
    unknown = unregistered_task(cfg)
    if unknown:  # its champion cannot be simulated here (retrain, evaluate)
        raise ValueError(f"{rd.path}: {unknown}")
    return ChampionRecord(
        run_dir=rd.path, env=env, size=size, controller=controller, mode=cfg.get("mode", "coopt"), seed=seed,
        body=champ.body, weights=champ.weights, fitness=champ.fitness, generation=champ.generation,
        source=cfg.get("source", ""), algorithm=str(cfg.get("algorithm", NEWER_KEY_DEFAULTS["algorithm"])),
    )


def load_champions(paths: Sequence, mode: str | None = "coopt") -> list[ChampionRecord]:
    """Champions of every run under `paths` (only co-optimisation runs by default)."""
    records = [load_champion(d) for d in find_run_dirs(paths)]
    if mode is not None:
        records = [r for r in records if r.mode == mode]
    if not records:
        kinds = [k for k in map(_other_kind, paths) if k]
        raise ValueError(f"no {'' if mode is None else mode + ' '}champions found under "
                         + ", ".join(str(p) for p in paths) + (f" ({'; '.join(kinds)}: no evolved champions)"
                                                               if kinds else ""))
    return records


def _other_kind(path) -> str | None:
    """'P is a tvox ppo directory' / '... a tvox landscape directory' for a directory of another kind."""
    import json

    path = Path(path)
    if (path / "landscape.json").is_file():
        return f"{path} is a tvox landscape directory"
    try:
        cfg = json.loads((path / "config.json").read_text())
    except (OSError, ValueError):
        return None
    return f"{path} is a tvox ppo directory" if isinstance(cfg, dict) and "task_id" in cfg and "env" not in cfg else None


def group_by_experiment(records: Sequence[ChampionRecord]) -> dict[str, list[ChampionRecord]]:
    groups: dict[str, list[ChampionRecord]] = {}
    for r in sorted(records, key=lambda r: (r.experiment, r.seed)):
        groups.setdefault(r.experiment, []).append(r)
    return groups


def transfer_problem(records: Sequence[ChampionRecord], env: str | None) -> None:
    """ValueError (one line) when `env` is not a world a run can use, or when it cannot hold the
    champions' bodies (their size x size bounding box overlaps its world at its robot cell, the
    same check as `evolve`'s); None (the default) means each champion's own env."""
    if env is None:
        return
    check_env(env)
    for source, recs in group_by_experiment(records).items():
        if recs[0].env == env:
            continue
        try:
            check_size_fits(env, recs[0].size)
        except ValueError as exc:
            raise ValueError(f"cannot move the champion bodies of {source} to {env}: {exc}") from None


def retrain_plans(records: Sequence[ChampionRecord], out, generations: int, controller: str = "modular",
                  env: str | None = None, **config_kw) -> list[tuple[EvolutionConfig, list[Path], list[np.ndarray]]]:
    """One retrain experiment per source experiment: configs, run dirs and the frozen bodies.

    Run dirs are OUT/{source experiment}-retrain-{controller}/seed{k}, so retraining fixed and
    modular champions of the same env and size never collide. `env` retrains the bodies in
    another world (transfer; default: each champion's own): run dirs are then
    OUT/{source experiment}-retrain-{controller}-on-{env}/seed{k}. Every plan is checked (a world
    that cannot hold the bodies raises ValueError) before any is returned.
    """
    transfer_problem(records, env)
    plans = []
    for source, recs in group_by_experiment(records).items():
        first = recs[0]
        seeds = tuple(r.seed for r in recs)
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"champions of {source} come from repeated seeds {list(seeds)}: "
                             "pass one experiment's output at a time")
        own = canonical_env(first.env, controller)  # 'Walker-v0' and 'walker' are one world
        target = own if env is None else canonical_env(env, controller)
        transfer = target != own
        cfg = EvolutionConfig(env=target, size=first.size, controller=controller, generations=generations,
                              seeds=seeds, mode="retrain", source=source,
                              source_env=own if transfer else "", **config_kw)
        name = retrain_experiment_name(source, controller, target if transfer else None)
        dirs = [Path(out) / name / f"seed{s}" for s in seeds]
        plans.append((cfg, dirs, [r.body for r in recs]))
    return plans


def cross_evaluate(records: Sequence[ChampionRecord], controller: str = "fixed",
                   evaluate: Callable | None = None, env: str | None = None, **eval_kw) -> pd.DataFrame:
    """Score every champion's body under `controller` (one batched call per env).

    A learnable `controller` reuses the champion's own weights, so it applies only to
    champions evolved with that controller. `env` scores every body in that world instead of
    its own (transfer; ValueError before anything is scored when the world cannot hold a body);
    the table's `env` stays the champion's own, `target_env` says where it was scored.
    """
    transfer_problem(records, env)
    if evaluate is None:
        from ..evaluation import evaluate
    rows = []
    for source_env in sorted({r.env for r in records}):
        recs = [r for r in records if r.env == source_env]
        target = source_env if env is None else canonical_env(env, controller)
        kw = dict(eval_kw)
        if controller in LEARNABLE_CONTROLLERS:
            bad = [str(r.run_dir) for r in recs if r.controller != controller]
            if bad:
                raise ValueError(f"controller {controller!r} needs champions evolved with it; "
                                 f"these were not: {', '.join(bad[:3])}")
            kw["weights"] = torch.stack([r.weights for r in recs])
        res = evaluate([r.body for r in recs], env=target, controller=controller, **kw)
        for r, f in zip(recs, np.asarray(res.fitness)):
            row = dict(setting=r.setting, env=r.env, size=r.size,
                       run_controller=r.controller, seed=r.seed, run_dir=str(r.run_dir),
                       evolved_fitness=r.fitness, controller=controller, fitness=float(f))
            if env is not None:
                row["target_env"] = target
            rows.append(row)
    return pd.DataFrame(rows)
