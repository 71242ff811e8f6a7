"""A synthetic 4-setting x 10-seed grid for the browser page: `write_synthetic_runs`' histories
with real champions to replay (valid random bodies, random modular weights, 500-step episodes)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from synthetic_runs import write_synthetic_runs
from taichi_vox.evo.genome import mutate_body, random_body
from taichi_vox.evo.storage import RunDir

GRID_SETTINGS = (("walker", 5), ("walker", 7), ("bridge", 5), ("bridge", 7))


def write_view_grid(root, *, settings=GRID_SETTINGS, seeds=range(1, 11), generations: int = 60, steps: int = 500,
                    seed: int = 0) -> Path:
    """`settings` (W5, W7, B5, B7) x fixed/modular x `seeds` co-optimisation runs and the retrain runs on their
    champion bodies, under `root` in `write_synthetic_runs`' layout, every episode `steps` env
    steps long. Each synthetic champion body is swapped for a valid one (the fixed champions of
    a setting are mutants of one body, as in the paper; a frozen body follows its source) and
    learnable champions get N(0, 0.3) weights, so every champion moves. Returns `root`."""
    root = Path(root)
    dirs = write_synthetic_runs(root, settings=settings, seeds=tuple(seeds), generations=generations, seed=seed)
    rng = np.random.default_rng(seed)
    swapped: dict[tuple, np.ndarray] = {}
    ancestors: dict[tuple, np.ndarray] = {}

    def valid(env, size, controller, body):
        key = (env, size, np.asarray(body).tobytes())
        if key not in swapped:
            if controller == "fixed":
                base = ancestors.setdefault((env, size), random_body(size, rng, 0.6))
                swapped[key] = mutate_body(base, rng, 0.1)
            else:
                swapped[key] = random_body(size, rng, 0.6)
        return swapped[key]

    for d in sorted(dirs, key=lambda d: RunDir(d).read_config()["mode"] != "coopt"):  # sources first
        rd = RunDir(d)
        cfg = rd.read_config()
        champ = rd.read_champion()
        source = cfg["controller"] if cfg["mode"] == "coopt" else "modular"
        champ.body = valid(cfg["env"], cfg["size"], source, champ.body)
        if cfg.get("body") is not None:
            cfg["body"] = champ.body.tolist()
        cfg["steps"] = steps
        rd.write_config(cfg)
        if cfg["controller"] != "fixed":
            champ.weights = torch.as_tensor(rng.normal(0, 0.3, champ.weights.numel()))
        rd.write_champion(champ, {"seed": cfg["seed"]})
    return root


def write_synthetic_view(root, out, *, steps: int = 500, every: int = 4, seed: int = 0) -> Path:
    """The page of `write_view_grid(root)` with made-up replays instead of simulated ones (no
    Taichi; for the load-time test): every champion's points drift forward and squash
    periodically with a little noise, the bridge decks sag under them; `steps` / `every` + 1
    frames each, as `tvox view` records them by default."""
    from taichi_vox.analysis import view as V
    from taichi_vox.envs import build_voxel_object
    from taichi_vox.evaluation import resolve_world

    write_view_grid(root, steps=steps, seed=seed)
    data = V.view_data(root, replays=False)
    rng = np.random.default_rng(seed)
    frame_steps = np.unique(np.r_[np.arange(0, steps + 1, every), steps])
    t = frame_steps[:, None, None] / steps
    for row in data["runs"]:
        world = resolve_world(row["env"])
        rest = build_voxel_object(np.asarray(row["body"]), world.robot_origin).positions
        height = rest[:, 1] - rest[:, 1].min()
        robot = np.repeat(rest[None], len(frame_steps), axis=0)
        robot[:, :, 0] += rng.uniform(0.5, 3.0) * t[:, :, 0]
        robot[:, :, 1] -= 0.15 * height * (0.5 + 0.5 * np.sin(2 * np.pi * frame_steps[:, None] / 20))
        robot += rng.normal(0, 0.002, robot.shape)
        deck = None
        if (~world.terrain.fixed).any():
            deck = np.repeat(world.terrain.positions[None], len(frame_steps), axis=0)
            dyn = ~world.terrain.fixed
            centre = robot[:, :, 0].mean(axis=1, keepdims=True)
            sag = 0.05 * np.exp(-((deck[:, :, 0] - centre) / 0.5) ** 2)
            deck[:, :, 1] -= np.where(dyn[None], sag, 0.0)
        entry = V.replay_entry(row["body"], row["env"], robot, deck, frame_steps=frame_steps,
                               label=f"{row['setting']} {row['group']} seed {row['seed']}",
                               fitness=row["champion_fitness"])
        row["replay"] = len(data["replays"])
        data["replays"].append(dict(entry, run=row["run"]))
    data["worlds"] = {e: V._world_entry(e) for e in sorted({r["env"] for r in data["replays"]})}
    out = Path(out)
    out.write_text(V.render_page(data), encoding="utf-8")
    return out
