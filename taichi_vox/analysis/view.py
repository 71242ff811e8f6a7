"""`tvox view`: one self-contained, offline HTML page of a run, an experiment or a whole grid.

The page (template ``view_page.html`` beside this module, plain JS, no library, no fetch) holds
the runs table (sortable, filterable; `tvox ppo` directories get one row per body), fitness and
diversity curves with hover values, two champion replay players (a PPO controller plays its
policy's mean action, `learn.replay`) drawn on canvases in the materials' colours, body tiles, and the
transfer matrix and the paper's claims table when the runs have them. Everything it shows is
one JSON document (`view_data`) embedded in the page.

Replays are re-simulated here: every champion of a group of runs that share env, controller,
episode length, precision and arch is recorded in one batched simulation
(`taichi_vox.evaluation.record_trajectories`), one frame every `every` env steps. Point tracks
are stored as integers of `QUANTUM` simulation units (voxel = 0.1), delta-encoded over frames,
zigzag + LEB128 varints, deflated, base64 (`encode_track`; the page's JS and `decode_track`
invert it).
World points that never move are stored once; only the moving ones get a track per replay.
"""
from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import threading
import warnings
import zlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from ..durable import atomic_write, make_dirs
from ..evo.storage import RunDir, RunDirError
from .render import MATERIAL_COLORS, MATERIAL_NAMES
from .runs import (OTHER_KIND_NAMES, RUN_COLUMNS, RunData, discover_other_runs, discover_runs, load_runs,
                   order_groups, order_settings)

QUANTUM = 1e-3  # simulation units per stored integer (1/100 of a voxel)
DEFAULT_EVERY = 4  # env steps between replay frames
CURVE_POINTS = 150  # generations kept per curve (evenly spaced, first and last included)
VIEW_NAME = "view.html"
TEMPLATE = "view_page.html"
DATA_MARK = "__TVOX_VIEW_DATA__"
STEPS_PER_SECOND = 50  # a replay at speed 1x shows this many env steps per second


class ViewError(ValueError):
    """Nothing to show (no run below the paths) or bad input; the message is one line."""


# ---------------------------------------------------------------- track encoding

def _zigzag_varints(values: np.ndarray) -> bytes:
    """LEB128 varints of zigzag-mapped int64 `values` (|v| < 64 takes one byte)."""
    z = ((values << 1) ^ (values >> 63)).astype(np.uint64)
    n_bytes = np.ones(len(z), dtype=np.int64)
    for k in range(1, 10):
        n_bytes += z >= np.uint64(1 << (7 * k))
    width = int(n_bytes.max()) if len(z) else 1
    k = np.arange(width)
    groups = ((z[:, None] >> (np.uint64(7) * k.astype(np.uint64))[None, :]) & np.uint64(0x7F)).astype(np.uint8)
    groups |= ((k[None, :] < n_bytes[:, None] - 1).astype(np.uint8) << 7)
    return groups[k[None, :] < n_bytes[:, None]].tobytes()


def _read_varints(data: bytes, count: int) -> np.ndarray:
    vals = np.zeros(count, dtype=np.int64)
    shift = acc = k = 0
    for byte in data:
        acc |= (byte & 0x7F) << shift
        if byte & 0x80:
            shift += 7
            continue
        if k == count:
            raise ValueError(f"track holds more than {count} values")
        vals[k] = (acc >> 1) ^ -(acc & 1)
        k += 1
        acc = shift = 0
    if k != count:
        raise ValueError(f"track holds {k} values, expected {count}")
    return vals


def encode_track(points, quantum: float = QUANTUM) -> str:
    """(F, P, 2) positions -> base64 text: integers of `quantum`, the first frame as is and each
    later frame as its difference from the one before, as zigzag LEB128 varints, deflated
    (zlib; the page inflates them with the browser's DecompressionStream). On the 4 x 10 grid's
    500-step replays deflate takes the varints from 3.9 MB to 1.1 MB: world points that barely
    move (bridge decks) give long runs of zero bytes."""
    q = np.rint(np.asarray(points, dtype=np.float64) / quantum).astype(np.int64)
    if q.ndim != 3 or q.shape[2] != 2:
        raise ValueError(f"a track is (frames, points, 2), got shape {q.shape}")
    d = np.diff(q, axis=0, prepend=np.zeros((1,) + q.shape[1:], np.int64))
    return base64.b64encode(zlib.compress(_zigzag_varints(d.reshape(-1)), 9)).decode("ascii")


def decode_track(text: str, frames: int, points: int, quantum: float = QUANTUM) -> np.ndarray:
    """The (frames, points, 2) positions `encode_track` stored (to within quantum / 2)."""
    raw = zlib.decompress(base64.b64decode(text))
    d = _read_varints(raw, frames * points * 2).reshape(frames, points, 2)
    return np.cumsum(d, axis=0) * quantum


# ---------------------------------------------------------------- worlds and replays

def _world_entry(env: str) -> dict:
    """The world's cells and rest points (static ones drawn from here, moving ones per replay)."""
    from ..evaluation import resolve_world

    w = resolve_world(env)
    t = w.terrain
    dynamic = np.flatnonzero(~t.fixed)
    keep = t.cell_type != 0
    return {"env": env, "points": np.round(t.positions, 4).reshape(-1).tolist(),
            "cells": t.cell_corners[keep].reshape(-1).tolist(), "types": t.cell_type[keep].tolist(),
            "dynamic": dynamic.tolist(), "goal_x": float(w.goal_x) if math.isfinite(w.goal_x) else None}


def replay_entry(body, env: str, robot_frames, world_frames=None, *, frame_steps=None, label: str = "",
                 fitness: float | None = None, quantum: float = QUANTUM) -> dict:
    """One replay as the page stores it: the body's cells and its point track (and the track
    of the world's moving points when `world_frames` (F, world points, 2) is given)."""
    from ..envs import build_voxel_object
    from ..evaluation import resolve_world

    world = resolve_world(env)
    robot = build_voxel_object(np.asarray(body, dtype=np.int64), world.robot_origin)
    rob = np.asarray(robot_frames, dtype=np.float64)
    if rob.ndim != 3 or rob.shape[1] < robot.n_points or rob.shape[2] != 2:
        raise ValueError(f"robot frames must be (frames, {robot.n_points} points, 2), got {rob.shape}")
    rob = rob[:, :robot.n_points]
    F = len(rob)
    steps = np.arange(F) if frame_steps is None else np.asarray(frame_steps, dtype=np.int64)[:F]
    keep = robot.cell_type != 0
    entry = {"env": env, "label": label, "fitness": None if fitness is None else float(fitness),
             "frames": F, "frame_steps": steps.tolist(), "points": robot.n_points,
             "cells": robot.cell_corners[keep].reshape(-1).tolist(), "types": robot.cell_type[keep].tolist(),
             "quantum": quantum, "track": encode_track(rob, quantum), "world_track": None}
    dyn = np.flatnonzero(~world.terrain.fixed)
    if world_frames is not None and len(dyn):
        wf = np.asarray(world_frames, dtype=np.float64)[:F, dyn]
        entry["world_track"] = encode_track(wf, quantum)
    return entry


def _champion_stamp(path, every: int, arch) -> tuple | None:
    """What identifies a recorded replay: the run, the frame spacing, the arch and its champion files."""
    rd = RunDir(path)
    try:
        files = [rd.file(name).stat() for name in (RunDir.CHAMPION, RunDir.CHAMPION_WEIGHTS, RunDir.CONFIG)]
    except OSError:
        return None
    return (str(path), every, arch, *((f.st_mtime_ns, f.st_size) for f in files))


def record_replays(runs: pd.DataFrame, *, every: int = DEFAULT_EVERY, arch: str | None = None,
                   cache: dict | None = None, progress=None) -> tuple[dict, list[str]]:
    """Replay entries of the champions of `runs` (rows of RunData.runs), keyed by ``run``.

    One batched simulation per group of runs sharing env, controller, steps, precision and
    arch (the runs' own, from config.json, unless `arch`); each replay's frames end at the
    step its episode ended. `cache` (a dict kept by the caller) skips champions already
    recorded with the same champion file. Returns (entries, notes about runs not replayed).
    """
    from ..envs.bodies import body_problem
    from ..evaluation import record_trajectories
    from ..evo.config import unregistered_task

    entries, notes, groups = {}, [], {}
    for run in runs.itertuples():
        stamp = _champion_stamp(run.path, every, arch)
        if cache is not None and stamp is not None and stamp in cache:
            entries[run.run] = cache[stamp]
            continue
        try:
            cfg, champ = RunDir(run.path).read_config(), RunDir(run.path).read_champion()
        except RunDirError as exc:
            notes.append(f"{run.path}: no replay ({exc})")
            continue
        unknown = unregistered_task(cfg)
        if unknown:
            notes.append(f"{run.path}: no replay ({unknown})")
            continue
        problem = body_problem(champ.body)
        if problem:  # one bad body would stop its whole batch
            notes.append(f"{run.path}: no replay (the champion body {problem})")
            continue
        controller = str(cfg.get("controller", "fixed"))
        size_key = champ.body.shape if controller == "global" else None
        key = (str(cfg.get("env", "walker")), controller, int(cfg.get("steps") or 0) or None,
               str(cfg.get("precision", "f64")), arch or str(cfg.get("arch", "cpu")), size_key)
        groups.setdefault(key, []).append((run, champ, stamp))
    for (env, controller, steps, precision, run_arch, _), members in groups.items():
        if controller == "ppo":  # a trained policy per run: played in its gymnasium env, one run at a time
            for run, champ, stamp in members:
                try:
                    e = _ppo_champion_replay(run, champ, every, run_arch)
                except (ValueError, RuntimeError, KeyError) as exc:
                    notes.append(f"{run.path}: no replay ({exc})")
                    continue
                entries[run.run] = e
                if cache is not None and stamp is not None:
                    cache[stamp] = e
            if progress is not None:
                progress(len(members))
            continue
        bodies = [c.body for _, c, _ in members]
        weights = None
        if controller != "fixed":
            import torch

            weights = torch.stack([c.weights.to(torch.float64).reshape(-1) for _, c, _ in members])
        try:
            rec = record_trajectories(bodies, env, controller, weights, steps, run_arch, precision, every=every)
        except (ValueError, RuntimeError) as exc:
            notes.extend(f"{r.path}: no replay ({exc})" for r, _, _ in members)
            continue
        for i, (run, champ, stamp) in enumerate(members):
            ended = int(rec.result.steps[i])
            F = int(np.searchsorted(rec.frame_steps, ended) + 1)
            label = f"{run.setting} {run.group} seed {run.seed}"
            e = replay_entry(champ.body, env, rec.robot[i, :F], rec.world[i, :F], frame_steps=rec.frame_steps[:F],
                             label=label, fitness=float(rec.result.fitness[i]))
            e["stored_fitness"] = float(champ.fitness)
            entries[run.run] = e
            if cache is not None and stamp is not None:
                cache[stamp] = e
        if progress is not None:
            progress(len(members))
    return entries, notes


def _policy_replays(episodes, every: int, arch: str, labels) -> list[dict]:
    """Replay entries of PPO policy episodes (`learn.replay`), re-simulated open loop."""
    from .render import policy_trajectories

    rec = policy_trajectories(episodes, arch=arch, every=every)
    out = []
    for i, body in enumerate(episodes.bodies):
        ended = int(min(episodes.lengths[i], rec.result.steps[i]))
        F = int(np.searchsorted(rec.frame_steps, ended) + 1)
        out.append(replay_entry(body, episodes.task_id, rec.robot[i, :F], rec.world[i, :F],
                                frame_steps=rec.frame_steps[:F], label=labels[i], fitness=float(episodes.returns[i])))
    return out


def _ppo_champion_replay(run, champ, every: int, arch: str) -> dict:
    from ..learn.replay import champion_episodes

    cfg = RunDir(run.path).read_config()
    episodes = champion_episodes(cfg, champ.body, champ.weights, arch=arch)
    (e,) = _policy_replays(episodes, every, arch, [f"{run.setting} {run.group} seed {run.seed}"])
    e["stored_fitness"] = float(champ.fitness)
    return e


def ppo_dir_rows(path, *, replays: bool, every: int = DEFAULT_EVERY, arch: str | None = None) -> tuple[list, list, list]:
    """The runs-table rows (one per body), replay entries and notes of a `tvox ppo` directory: a
    training run of PPO on given bodies, shown beside evolution runs with its eval return."""
    from ..evo.settings import setting_name
    from ..learn.replay import ppo_dir_episodes

    path = Path(path)
    cfg = json.loads((path / "config.json").read_text())
    summary_file = path / "summary.json"
    summary = json.loads(summary_file.read_text()) if summary_file.exists() else {}
    returns = summary.get("eval_return") or [None] * len(cfg["bodies"])
    rows, reps, notes = [], [], []
    if replays:
        try:
            labels = [f"tvox ppo {path.name} {b['name']}" for b in cfg["bodies"]]
            reps = _policy_replays(ppo_dir_episodes(path, arch=arch or "cpu"), every, arch or "cpu", labels)
        except (ValueError, RuntimeError, OSError) as exc:
            notes.append(f"{path}: no replay ({exc})")
    for i, b in enumerate(cfg["bodies"]):
        body = np.asarray(b["structure"], dtype=np.int64)
        rows.append({"run": f"{path}#{b['name']}", "experiment": f"tvox ppo {path.name}",
                     "setting": setting_name(cfg["task_id"], max(body.shape)), "group": "tvox ppo (given body)",
                     "controller": "ppo", "mode": "tvox ppo", "seed": cfg.get("seed"),
                     "champion_fitness": _finite(returns[i]), "final_fitness": _finite(returns[i]),
                     "generations": None, "wall_time": _finite(summary.get("wall_seconds_this_process"), 2),
                     "env": cfg["task_id"], "body": body.tolist(), "replay": None, "note": None,
                     "_replay": reps[i] if i < len(reps) else None})
    if not summary:
        notes.append(f"{path}: the tvox ppo run has not finished (no summary.json yet)")
    return rows, reps, notes


# ---------------------------------------------------------------- page data

def _experiment(path) -> str:
    return Path(path).parent.name or Path(path).name


def _finite(x, digits: int = 6):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return round(x, digits) if math.isfinite(x) else None


def _curve_grid(last: int, n: int = CURVE_POINTS) -> np.ndarray:
    return np.unique(np.round(np.linspace(0, max(0, last), min(n, last + 1))).astype(np.int64))


def _step_values(gens: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """values at each grid generation: the last recorded row at or before it (NaN before the first)."""
    idx = np.searchsorted(gens, grid, side="right") - 1
    out = np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)
    out[grid > gens[-1]] = np.nan
    return out


def _curves(data: RunData, order: list[str]) -> dict:
    """Per run and per experiment (mean over its seeds, experiments in `order`): best-so-far
    fitness and mean pairwise Hamming diversity at up to CURVE_POINTS generations."""
    h = data.history
    has_div = "mean_hamming" in h.columns and h["mean_hamming"].notna().any()
    per_run, by_exp = {}, {}
    for run, g in h.groupby("run", sort=False):
        g = g.sort_values("generation")
        gens = g["generation"].to_numpy(np.int64)
        grid = _curve_grid(int(gens[-1]))
        fit = _step_values(gens, g["best_so_far"].to_numpy(float), grid)
        div = _step_values(gens, g["mean_hamming"].to_numpy(float), grid) if has_div else None
        per_run[run] = (grid, fit, div)
    exp_of = dict(zip(data.runs["run"], data.runs["experiment"]))
    for run, v in per_run.items():
        by_exp.setdefault(exp_of.get(run, "?"), []).append(v)

    def rounded(a):
        return [None if not np.isfinite(x) else round(float(x), 4) for x in a]

    experiments = []
    rank = {e: i for i, e in enumerate(order)}
    for exp, vals in sorted(by_exp.items(), key=lambda kv: (rank.get(kv[0], len(rank)), kv[0])):
        grid = _curve_grid(max(int(v[0][-1]) for v in vals))
        fits = np.array([_step_values(v[0], v[1], grid) for v in vals])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a generation no run reached: NaN
            fit_mean = np.nanmean(fits, axis=0)
            div_mean = (np.nanmean(np.array([_step_values(v[0], v[2], grid) for v in vals]), axis=0)
                        if has_div else None)
        experiments.append({"experiment": exp, "generation": grid.tolist(), "fitness": rounded(fit_mean),
                            "diversity": None if div_mean is None else rounded(div_mean), "n": len(vals)})
    runs = {run: {"generation": v[0].tolist(), "fitness": rounded(v[1]),
                  "diversity": None if v[2] is None else rounded(v[2])} for run, v in per_run.items()}
    return {"experiments": experiments, "runs": runs, "has_diversity": bool(has_div)}


def _claims(data: RunData, paths) -> list[dict]:
    from .report import headline

    fom = None
    for p in paths:
        f = Path(p) / "evaluate" / "fixed-on-modular.csv"
        if f.exists():
            fom = pd.read_csv(f)
    coopt = data.runs[data.runs["mode"] == "coopt"]["group"]
    if not ({"fixed", "modular"} <= set(coopt)):
        return []
    _, claims = headline(data, fom)
    return [{"claim": c["claim"], "setting": c["setting"], "holds": c["holds"], "detail": c["detail"],
             "paper_setting": bool(c["paper_setting"])} for c in claims]


def _transfer(data: RunData) -> list[dict]:
    from .figures import has_transfer_data, transfer_cells

    if not has_transfer_data(data):
        return []
    cells = transfer_cells(data, n_boot=500)
    return [{"panel": c.panel, "kind": c.kind, "source": c.source, "target": c.target, "diagonal": bool(c.diagonal),
             "median": _finite(c.median, 4), "low": _finite(c.low, 4), "high": _finite(c.high, 4), "n": int(c.n)}
            for c in cells.itertuples()]


def _empty_run_data() -> RunData:
    return RunData(pd.DataFrame(columns=RUN_COLUMNS), pd.DataFrame(columns=["run", "generation", "best_so_far"]))


def _load(paths) -> tuple[RunData, list[dict], pd.DataFrame]:
    """load_runs, with every run directory it skipped as a damaged entry naming why, and the
    directories of other kinds (`runs.discover_other_runs`); no evolution run but such a
    directory gives an empty RunData."""
    for p in paths:
        if not Path(p).exists():
            raise ViewError(f"path {p} does not exist")
    other = discover_other_runs(paths)
    try:
        dirs = discover_runs(paths)
    except ValueError as exc:
        if len(other):
            return _empty_run_data(), [], other
        raise ViewError(str(exc)) from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            data = load_runs(paths)
        except ValueError as exc:
            raise ViewError(str(exc).splitlines()[0]) from None
    for w in caught:  # still said on the console, as load_runs says it
        warnings.warn(w.message, w.category, stacklevel=3)
    loaded = {Path(p).resolve() for p in data.runs["path"]}
    messages = [str(w.message) for w in caught]
    damaged = []
    for d in dirs:
        if d in loaded:
            continue
        why = next((m.split(": ", 1)[1] for m in messages if str(d) in m), "could not be read")
        damaged.append({"path": str(d), "experiment": _experiment(d), "note": why})
    for m in messages:
        if m.startswith("skipping transfer table"):
            damaged.append({"path": "", "experiment": "", "note": m})
    return data, damaged, other


def view_data(paths, *, replays: bool = True, every: int = DEFAULT_EVERY, arch: str | None = None,
              title: str | None = None, cache: dict | None = None, progress=None) -> dict:
    """Everything the page shows, as one JSON-ready dict (see the module docstring).

    Raises ViewError (one line) when no run is found below `paths` or none can be loaded; a
    damaged run among good ones is listed in the runs table with a note instead.
    """
    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    if not paths:
        raise ViewError("no path given")
    data, damaged, other = _load(paths)
    settings = order_settings(data.runs["setting"].unique())
    groups = order_groups(data.runs["group"].unique())
    runs = (data.runs.assign(_s=data.runs["setting"].map(settings.index), _g=data.runs["group"].map(groups.index))
            .sort_values(["_s", "_g", "seed", "run"]).drop(columns=["_s", "_g"]))  # the paper's order
    entries, notes = record_replays(runs, every=every, arch=arch, cache=cache, progress=progress) if replays else ({}, [])
    wall = data.history.groupby("run")["wall_time"].max() if "wall_time" in data.history.columns else pd.Series(dtype=float)
    replay_list, rows = [], []
    for r in runs.itertuples():
        rep = entries.get(r.run)
        if rep is not None:
            replay_list.append(dict(rep, run=r.run))
        rows.append({"run": r.run, "experiment": r.experiment, "setting": r.setting, "group": r.group,
                     "controller": r.controller, "mode": r.mode, "seed": None if pd.isna(r.seed) else int(r.seed),
                     "champion_fitness": _finite(r.champion_fitness), "final_fitness": _finite(r.final_fitness),
                     "generations": None if pd.isna(r.last_generation) else int(r.last_generation),
                     "wall_time": _finite(wall.get(r.run), 2), "env": r.env,
                     "body": None if r.champion_body is None else np.asarray(r.champion_body).tolist(),
                     "replay": len(replay_list) - 1 if rep is not None else None, "note": None})
    other_notes = []
    for path, kind in zip(other["path"], other["kind"]):
        if kind == "ppo":
            ppo_rows, _, ppo_notes = ppo_dir_rows(path, replays=replays, every=every, arch=arch)
            other_notes += ppo_notes
            for row in ppo_rows:
                rep = row.pop("_replay")
                if rep is not None:
                    replay_list.append(dict(rep, run=row["run"]))
                    row["replay"] = len(replay_list) - 1
                rows.append(row)
            if progress is not None and replays:
                progress(len(ppo_rows))
        else:
            other_notes.append(f"{path}: a {OTHER_KIND_NAMES.get(kind, kind)}, not shown here; "
                               f"tvox figures {path} draws its figures")
    for d in damaged:
        if d["path"]:
            rows.append({"run": d["path"], "experiment": d["experiment"], "setting": None, "group": None,
                         "controller": None, "mode": None, "seed": _seed_of(d["path"]), "champion_fitness": None,
                         "final_fitness": None, "generations": None, "wall_time": None, "env": None, "body": None,
                         "replay": None, "note": f"damaged: {d['note']}"})
    worlds = {e: _world_entry(e) for e in sorted({rep["env"] for rep in replay_list})}
    from .. import __version__

    experiments = list(dict.fromkeys(row["experiment"] for row in rows if row["setting"]))
    return {
        "title": title or _title(paths),
        "generated": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "version": __version__,
        "materials": {str(k): v for k, v in MATERIAL_COLORS.items()},
        "material_names": {str(k): v for k, v in MATERIAL_NAMES.items()},
        "steps_per_second": STEPS_PER_SECOND,
        "runs": rows, "experiments": experiments,
        "settings": order_settings([*settings, *(row["setting"] for row in rows if row["setting"])]),
        "curves": _curves(data, experiments), "replays": replay_list, "worlds": worlds,
        "claims": _claims(data, paths), "transfer": _transfer(data),
        "notes": [d["note"] for d in damaged if not d["path"]] + notes + other_notes,
        "live": False,
    }


def _seed_of(path: str):
    name = Path(path).name
    return int(name[4:]) if name.startswith("seed") and name[4:].isdigit() else None


def _title(paths) -> str:
    return "taichi_vox: " + ", ".join(Path(p).resolve().name for p in paths)


# ---------------------------------------------------------------- the page

def _template() -> str:
    return resources.files(__package__).joinpath(TEMPLATE).read_text(encoding="utf-8")


def _json_for_script(data: dict) -> str:
    """JSON safe inside a <script> element (no '</' or '<!--' can close or open anything)."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render_page(data: dict) -> str:
    """The self-contained HTML page of `data` (a `view_data` dict)."""
    page = _template()
    if DATA_MARK not in page:
        raise RuntimeError(f"{TEMPLATE} lacks its data mark {DATA_MARK}")
    return page.replace("__TVOX_VIEW_TITLE__", html.escape(str(data.get("title", "taichi_vox")))).replace(
        DATA_MARK, _json_for_script(data))


def _write_page(out: Path, text: str) -> Path:
    make_dirs(out.parent)
    atomic_write(out, text.encode("utf-8"))
    return out


def write_view(paths, out, **kwargs) -> Path:
    """Write the page of the runs below `paths` to `out` (atomically; nothing is written when
    ViewError is raised). Keyword arguments go to `view_data`."""
    out = Path(out)
    page = render_page(view_data(paths, **kwargs))
    return _write_page(out, page)


def _empty_data(title: str, notes: list[str]) -> dict:
    """A `view_data` dict with nothing in it but a title and notes."""
    return {"title": title, "generated": "", "version": "",
            "materials": {str(k): v for k, v in MATERIAL_COLORS.items()},
            "material_names": {str(k): v for k, v in MATERIAL_NAMES.items()},
            "steps_per_second": STEPS_PER_SECOND, "runs": [], "experiments": [], "settings": [],
            "curves": {"experiments": [], "runs": {}, "has_diversity": False}, "replays": [], "worlds": {},
            "claims": [], "transfer": [], "notes": notes, "live": False}


# ---------------------------------------------------------------- notebooks

@dataclass
class ReplayHTML:
    """Replay players for a notebook: Jupyter shows `_repr_html_` (the page in an iframe)."""

    page: str
    height: int = 420

    def _repr_html_(self) -> str:
        return (f'<iframe srcdoc="{html.escape(self.page, quote=True)}" style="width:100%;height:{self.height}px;'
                f'border:0" sandbox="allow-scripts"></iframe>')

    def save(self, path) -> Path:
        return _write_page(Path(path), self.page)


def replay_html(bodies, trajectories, env: str = "walker", *, labels=None, fitness=None, world_trajectories=None,
                frame_steps=None, height: int = 420) -> ReplayHTML:
    """Replay players of `bodies` moving along `trajectories` (one (F, n, 2) robot point array
    per body, e.g. `record_trajectories(...).robot[i]` or `record_trajectory(...)[0]`) in
    `env`; `world_trajectories` optionally gives each one's world points (F, m, 2). The first
    two play side by side; a selector picks any of them."""
    bodies = list(bodies)
    trajectories = list(trajectories)
    if not bodies or len(bodies) != len(trajectories):
        raise ValueError(f"give one trajectory per body: {len(bodies)} bodies, {len(trajectories)} trajectories")
    labels = list(labels) if labels is not None else [f"robot {i}" for i in range(len(bodies))]
    reps = []
    for i, (b, t) in enumerate(zip(bodies, trajectories)):
        w = None if world_trajectories is None else world_trajectories[i]
        reps.append(dict(replay_entry(b, env, t, w, frame_steps=frame_steps, label=labels[i],
                                      fitness=None if fitness is None else fitness[i]), run=labels[i]))
    data = dict(_empty_data("taichi_vox replay", []), replays=reps, worlds={env: _world_entry(env)},
                replay_only=True)
    return ReplayHTML(render_page(data), height)


# ---------------------------------------------------------------- serving

def _signature(paths) -> tuple:
    """What changes when a run below `paths` writes a file the page shows."""
    items = []
    for root in paths:
        root = Path(root)
        if not root.exists():
            continue
        for f in sorted(root.rglob("*")):
            if f.name in ("config.json", "history.parquet", "champion.json", "champion.pt", "summary.json") or (
                    f.suffix == ".csv" and f.name.startswith(("evaluate-", "fixed-on-modular"))):
                try:
                    st = f.stat()
                except OSError:
                    continue
                items.append((str(f), st.st_mtime_ns, st.st_size))
    return tuple(items)


class ViewServer:
    """Serves the page of `paths` on http://HOST:PORT/ and rebuilds it when a run's files change
    (checked every `interval` seconds); the served page polls /version and reloads itself."""

    def __init__(self, paths, *, host: str = "127.0.0.1", port: int = 8765, interval: float = 5.0, **view_kwargs):
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

        self.paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
        self.interval = float(interval)
        self.view_kwargs = view_kwargs
        self._cache: dict = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.version = 0
        self.page = ""
        self.signature = None
        self.error: str | None = None
        self.rebuild()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 (http.server's name)
                if self.path.split("?")[0] == "/version":
                    body = json.dumps({"version": server.version, "error": server.error}).encode()
                    ctype = "application/json"
                elif self.path.split("?")[0] in ("/", "/index.html", "/" + VIEW_NAME):
                    with server._lock:
                        body = server.page.encode("utf-8")
                    ctype = "text/html; charset=utf-8"
                else:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", ctype)
                self.send_header("Cache-Control", "no-store")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):  # quiet
                pass

        self.httpd = ThreadingHTTPServer((host, int(port)), Handler)
        self.url = f"http://{host}:{self.httpd.server_address[1]}/"

    def rebuild(self) -> bool:
        """Rebuild the page when the runs' files changed; True when it did."""
        sig = _signature(self.paths)
        if sig == self.signature:
            return False
        try:
            data = view_data(self.paths, cache=self._cache, **self.view_kwargs)
        except ViewError as exc:  # nothing there yet: a page that says so, and keep polling
            data = None
            self.error = str(exc)
        if data is None:
            data = _empty_data(_title(self.paths), [self.error])
        else:
            self.error = None
        data.update(live=True, live_version=self.version + 1)
        page = render_page(data)
        with self._lock:
            self.page = page
            self.signature = sig
            self.version += 1
        return True

    def _watch(self):
        while not self._stop.wait(self.interval):
            self.rebuild()

    def serve_forever(self):
        watcher = threading.Thread(target=self._watch, daemon=True)
        watcher.start()
        try:
            self.httpd.serve_forever(poll_interval=0.2)
        finally:
            self._stop.set()
            self.httpd.server_close()

    def shutdown(self):
        self._stop.set()
        self.httpd.shutdown()


__all__ = [
    "ViewError", "encode_track", "decode_track", "replay_entry", "record_replays", "view_data", "render_page",
    "write_view", "replay_html", "ReplayHTML", "ViewServer", "QUANTUM", "DEFAULT_EVERY", "VIEW_NAME",
]
