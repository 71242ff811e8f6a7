"""Discover run directories written by `taichi_vox.evo` and load them as tidy DataFrames.

A run directory holds ``config.json`` and ``history.parquet`` (and normally ``champion.json``
and ``champion.pt``); see `taichi_vox.evo.storage` for the format. `load_runs` returns a
`RunData` with

* ``runs``: one row per run -- ``run`` (unique id: the resolved path as a string), ``path``,
  ``setting`` ('W5', 'B7', ...), ``env``, ``size``, ``controller``, ``mode``, ``seed``,
  ``group`` (see `group_label`), ``source_controller`` (controller whose champion body a
  retrain run froze, or None), ``source_env`` (transfer runs: the env the frozen body was
  evolved in, when not ``env``; else None), ``generations`` (as configured), ``last_generation`` (last
  row of the history), ``final_fitness`` (best-so-far fitness at the last generation, i.e.
  max of ``best_fitness`` over the history), ``champion_fitness``, ``champion_generation``,
  ``champion_id`` and ``champion_body`` (an int64 (s, s) array).
* ``history``: every history row, with the run's ``run``, ``setting``, ``group``,
  ``controller``, ``mode`` and ``seed`` prepended and a ``best_so_far`` column (cummax of
  ``best_fitness`` over generations within the run).

Runs are keyed by experiment directory: ``experiment`` is its folder's name ('walker5-modular'), and where two loaded experiment directories share a name (e.g.
``tvox view runs/sig runs/nosig``) both the ``experiment`` and the ``group`` of their runs get the
directory holding them in brackets ('modular [runs/sig]'), so nothing averages across them.
``algorithm`` is the run's search strategy, ``coopt`` whether it co-optimised its body.
Runs of 'Walker-v0' / 'BridgeWalker-v0' with a controller other than 'ppo' (written before
those names became the paper's worlds) are read as 'walker' / 'bridge' (`settings.canonical_env`).
Directories of other kinds are not evolution runs: ``other_runs`` lists them with their kind
(`tvox ppo` training directories, landscape directories).

* ``transfer_evaluations``: one row per champion body scored in another task, from the
  ``evaluate-{controller}-on-{ENV}.csv`` tables (`tvox evaluate --from-champions RUNS --env
  OTHER`) at or below the same paths (see `discover_transfer_evaluations`; columns
  TRANSFER_EVALUATION_COLUMNS: the table's own, ``setting`` the bodies' source setting,
  ``target_setting`` where they were scored, ``file`` the table). Only rows whose
  ``target_env`` differs from ``env``; a file reached twice counts once; empty when none.

Every file is read through `taichi_vox.evo.storage.RunDir`; a run with a missing or damaged
file is skipped with a warning naming the file (`strict=True` raises its RunDirError); so is a
damaged evaluate table or one missing a required column (TransferTableError).
Fitness is kept exactly as stored (the paper's shifted R = Δx + goal - 3 unstable - 0.05 per
decision + 5 on walker and bridge, a task's episode return elsewhere; `evaluation`).
"""
from __future__ import annotations

import fnmatch
import logging
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

import os

from ..controllers.constants import EVOLVE_CONTROLLERS
from ..evo.settings import DEFAULT_ALGORITHM, canonical_env, setting_name, setting_order_key
from ..evo.storage import EVALUATE_TABLE_PATTERN, RunDir, RunDirError, TableReadError, read_table

log = logging.getLogger(__name__)

COOPT_GROUPS = EVOLVE_CONTROLLERS  # a co-optimisation run's group is its controller (ppo included)
PLACE_MARK = " ["  # 'modular [runs/sig]': a group whose name repeats in another experiment directory

# Keys under which a retrain (or frozen-body) config may name the controller of the run whose
# champion body it froze; a nested dict under any of the `_SOURCE_DICT_KEYS` may carry
# 'controller' (or a 'path'/'run_dir' to that run). The first one present wins.
_SOURCE_KEYS = ("source_controller", "body_source_controller", "body_controller", "body_source",
                "source_run_controller")
_SOURCE_DICT_KEYS = ("source", "body_from", "source_run", "retrain_source", "origin")
_SOURCE_PATH_KEYS = ("source_run_dir", "source_dir", "source_path", "body_path", "source_run")

RUN_COLUMNS = [
    "run", "path", "setting", "env", "size", "controller", "mode", "seed", "group",
    "source_controller", "source_env", "generations", "last_generation", "final_fitness", "champion_fitness",
    "champion_generation", "champion_id", "champion_body", "experiment", "algorithm", "coopt",
]
OTHER_RUN_COLUMNS = ["path", "kind"]

# `tvox evaluate --env OTHER` tables (see `taichi_vox.evo.champions.cross_evaluate`)
TRANSFER_TABLE_PATTERN = EVALUATE_TABLE_PATTERN
TRANSFER_TABLE_REQUIRED = ("env", "size", "run_controller", "controller", "fitness", "target_env")
TRANSFER_EVALUATION_COLUMNS = [
    "file", "setting", "env", "size", "run_controller", "seed", "run_dir", "evolved_fitness",
    "controller", "fitness", "target_env", "target_setting",
]


class TransferTableError(ValueError):
    """An evaluate-*-on-*.csv table is unreadable or lacks a required column (the message names it)."""


def _no_transfer_evaluations() -> pd.DataFrame:
    return pd.DataFrame(columns=TRANSFER_EVALUATION_COLUMNS)


@dataclass
class RunData:
    """Loaded runs: ``runs`` (one row per run), ``history`` (one row per run and generation) and
    ``transfer_evaluations`` (champion bodies scored in another task; empty by default)."""

    runs: pd.DataFrame
    history: pd.DataFrame
    transfer_evaluations: pd.DataFrame = field(default_factory=_no_transfer_evaluations)
    other_runs: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=OTHER_RUN_COLUMNS))

    def __iter__(self):  # allows `runs, history = load_runs(...)`
        return iter((self.runs, self.history))

    def __len__(self) -> int:
        return len(self.runs)

    def settings(self) -> list[str]:
        return order_settings(self.runs["setting"].unique())

    def subset(self, mask) -> "RunData":
        """Runs where `mask` (boolean Series over ``runs``) is true, with their history (the
        transfer evaluations, which belong to no loaded run, are kept whole)."""
        runs = self.runs[mask].reset_index(drop=True)
        hist = self.history[self.history["run"].isin(set(runs["run"]))].reset_index(drop=True)
        return RunData(runs, hist, self.transfer_evaluations, self.other_runs)


def order_settings(settings: Iterable[str]) -> list[str]:
    """Worlds in WORLD_NAMES order (walker, then bridge), each by size: W5, W7, B5, B7 (the
    paper's order); then tasks in registry order, each by size ('Climber-v0:5'); then others."""
    return sorted(dict.fromkeys(settings), key=setting_order_key)


def base_group(group: str) -> str:
    """A group's name without the place that tells repeated names apart: 'modular [runs/sig]' -> 'modular'."""
    g = str(group)
    return g[:g.index(PLACE_MARK)] if g.endswith("]") and PLACE_MARK in g else g


def order_groups(groups: Iterable[str]) -> list[str]:
    """Co-opt controllers first (fixed, modular, global, ppo), then derived groups sorted; a
    group told apart by its place follows its name's position."""
    groups = list(dict.fromkeys(groups))
    rank = {g: i for i, g in enumerate(COOPT_GROUPS)}
    return sorted(groups, key=lambda g: (rank.get(base_group(g), len(rank)), base_group(g), g))


# ---------------------------------------------------------------- discovery

def _as_paths(paths) -> list[Path]:
    if isinstance(paths, (str, Path)):
        paths = [paths]
    return [Path(p) for p in paths]


def discover_runs(paths) -> list[Path]:
    """Run directories (holding config.json and history.parquet) at or below `paths`.

    `paths` is one path or an iterable of paths; each may be a run directory itself or any
    directory above run directories (searched recursively). Sorted, without duplicates.
    Raises ValueError when a given path does not exist or nothing is found.
    """
    found: dict[Path, None] = {}
    roots = _as_paths(paths)
    if not roots:
        raise ValueError("no paths given to search for run directories")
    for root in roots:
        if not root.exists():
            raise ValueError(f"path {root} does not exist")
        if root.is_file():
            if root.name not in (RunDir.CONFIG, RunDir.HISTORY):
                continue
            root = root.parent
        for d in RunDir.below(root, RunDir.HISTORY):
            if other_kind(d.path) is None:  # a tvox ppo directory holds both files too
                found[d.path.resolve()] = None
    if not found:
        other = discover_other_runs(roots)
        kinds = f"; found {describe_other_runs(other)}" if len(other) else ""
        raise ValueError(
            "no run directories (evolution runs of tvox evolve, retrain or grid: a directory holding config.json and "
            "history.parquet) found under " + ", ".join(str(p) for p in roots) + kinds
        )
    return sorted(found)


def other_kind(path) -> str | None:
    """'ppo' for a `tvox ppo` directory, 'landscape' for a landscape directory, else None."""
    from ..learn.replay import is_ppo_dir

    path = Path(path)
    if is_ppo_dir(path):
        return "ppo"
    if (path / "landscape.json").is_file():
        return "landscape"
    return None


OTHER_KIND_NAMES = {"ppo": "tvox ppo training directory (PPO on given bodies)",
                    "landscape": "tvox landscape directory (controllers evolved on every body of a box)"}


def discover_other_runs(paths) -> pd.DataFrame:
    """Directories at or below `paths` that hold results of another kind than an evolution run
    (OTHER_RUN_COLUMNS: path, kind 'ppo' or 'landscape'), sorted, resolved."""
    found: dict[Path, str] = {}
    for root in _as_paths(paths):
        if not root.is_dir():
            continue
        for marker in ("config.json", "landscape.json"):
            for f in sorted(root.rglob(marker)):
                kind = other_kind(f.parent)
                if kind is not None:
                    found.setdefault(f.parent.resolve(), kind)
    return pd.DataFrame([{"path": p, "kind": k} for p, k in sorted(found.items())], columns=OTHER_RUN_COLUMNS)


def describe_other_runs(other: pd.DataFrame) -> str:
    """'a tvox ppo training directory (...) at pp' for each of `other`, joined."""
    return "; ".join(f"{OTHER_KIND_NAMES.get(k, k)} at {_shown(p)}" for p, k in zip(other["path"], other["kind"]))


def _shown(path) -> str:
    """`path` relative to the working directory when below it, else as it is."""
    p = Path(path)
    try:
        rel = os.path.relpath(p)
    except ValueError:  # another drive
        return str(p)
    return rel if not rel.startswith("..") else str(p)


def discover_transfer_evaluations(paths) -> list[Path]:
    """The ``evaluate-*-on-*.csv`` tables at or below `paths` (a path may also be such a file),
    resolved, sorted, without duplicates (a file reached through two paths is listed once).
    Nothing found is an empty list; a path that does not exist raises ValueError."""
    found: dict[Path, None] = {}
    for root in _as_paths(paths):
        if not root.exists():
            raise ValueError(f"path {root} does not exist")
        if root.is_file():
            files = [root] if fnmatch.fnmatch(root.name, TRANSFER_TABLE_PATTERN) else []
        else:
            files = sorted(root.rglob(TRANSFER_TABLE_PATTERN))
        for f in files:
            if f.is_file():
                found[f.resolve()] = None
    return sorted(found)


# ---------------------------------------------------------------- labels

def _controller_of_run_dir(path) -> str | None:
    """The controller of the co-optimisation run at `path`; None when `path` holds no run
    (a damaged config.json there raises RunDirError)."""
    rd = RunDir(path)
    if not rd.has(RunDir.CONFIG):
        return None
    cfg = rd.read_config()
    if cfg.get("mode", "coopt") == "coopt":
        return cfg.get("controller")
    return None


def source_controller_of(config: dict) -> str | None:
    """The controller of the run whose champion body `config` froze, when the config says so.

    Looks at keys such as 'source_controller' / 'body_source' (a controller name), a nested
    dict under 'source' / 'source_run' / 'body_from' holding 'controller' (or a run directory
    under 'path' / 'run_dir'), or a path to the source run directory ('source_run_dir', ...),
    whose config.json is read. Returns None when nothing tells.
    """
    for k in _SOURCE_KEYS:
        v = config.get(k)
        if isinstance(v, str) and v:
            if v in COOPT_GROUPS:
                return v
            c = _controller_of_run_dir(v)
            if c:
                return c
    for k in _SOURCE_DICT_KEYS:
        v = config.get(k)
        if isinstance(v, dict):
            c = v.get("controller") or v.get("source_controller")
            if isinstance(c, str) and c:
                return c
            for pk in ("path", "run_dir", "dir"):
                if isinstance(v.get(pk), str):
                    c = _controller_of_run_dir(v[pk])
                    if c:
                        return c
        elif isinstance(v, str) and v in COOPT_GROUPS:
            return v
    for k in _SOURCE_PATH_KEYS:
        v = config.get(k)
        if isinstance(v, str) and v:
            c = _controller_of_run_dir(v)
            if c:
                return c
    return None


def group_label(controller: str, mode: str, source_controller: str | None,
                frozen_body: bool = False) -> str:
    """Label of the experimental group a run belongs to.

    * co-optimisation: the controller name ('fixed', 'modular', 'global');
    * mode 'retrain' (learnable controller on a frozen body):
      '<controller> retrained on <source> bodies' when the source controller is known,
      otherwise 'retrained';
    * a fixed controller with a frozen body (any non-coopt mode): 'fixed controller on
      <source> bodies' (or 'fixed controller on frozen bodies').
    """
    if mode == "coopt" and not frozen_body:
        return str(controller)
    if controller == "fixed":
        return f"fixed controller on {source_controller or 'frozen'} bodies"
    if source_controller:
        return f"{controller} retrained on {source_controller} bodies"
    return "retrained"


# ---------------------------------------------------------------- loading

def _int_or_none(x):
    try:
        return None if x is None else int(x)
    except (TypeError, ValueError):
        return None


def _body_or_none(b):
    if b is None:
        return None
    try:
        arr = np.asarray(b, dtype=np.int64)
    except (TypeError, ValueError):
        return None
    return arr if arr.ndim == 2 and arr.size else None


def _load_one(run_dir: Path):
    rd = RunDir(run_dir)
    cfg = rd.read_config()
    hist = rd.read_history()
    champ = rd.read_champion()

    controller = str(cfg.get("controller", "?"))
    env = canonical_env(cfg.get("env", "?"), controller)  # an older run's Walker-v0 is walker
    size = _int_or_none(cfg.get("size"))
    frozen = _body_or_none(cfg.get("body"))
    if size is None:
        size = int(champ.body.shape[0])
    mode = str(cfg.get("mode", "coopt"))
    seed = _int_or_none(cfg.get("seed"))
    src = source_controller_of(cfg)
    bsf = hist["best_fitness"].astype(float).cummax()
    row = {
        "run": str(run_dir),
        "path": run_dir,
        "setting": setting_name(env, size),
        "env": env,
        "size": size,
        "controller": controller,
        "mode": mode,
        "seed": seed,
        "group": cfg.get("group") if isinstance(cfg.get("group"), str) else None,
        "source_controller": src,
        "source_env": cfg.get("source_env") if isinstance(cfg.get("source_env"), str) and cfg.get("source_env")
        else None,
        "generations": _int_or_none(cfg.get("generations")),
        "last_generation": int(hist["generation"].iloc[-1]) if len(hist) else None,
        "final_fitness": float(bsf.iloc[-1]) if len(hist) else float("nan"),
        "champion_fitness": champ.fitness,
        "champion_generation": champ.generation,
        "champion_id": champ.id,
        "champion_body": champ.body,
        "experiment": run_dir.parent.name or run_dir.name,  # the folder: retrain runs' config names the mode only
        "algorithm": str(cfg.get("algorithm") or DEFAULT_ALGORITHM),
        "coopt": mode == "coopt" and frozen is None,
        "_frozen_body": frozen,
    }
    hist = hist.copy()
    hist["best_so_far"] = bsf.to_numpy()
    return row, hist


def _infer_sources(rows: list[dict]) -> None:
    """Fill source_controller of frozen-body runs by matching their body against the champion
    bodies of co-optimisation runs of the same env and size (only when the controller is unique,
    among all matches or else among the matches of the same seed)."""
    champs: dict[tuple, list] = {}
    for r in rows:
        if r["mode"] == "coopt" and r["_frozen_body"] is None and r["champion_body"] is not None:
            key = (r["env"], r["size"], r["champion_body"].tobytes(), r["champion_body"].shape)
            champs.setdefault(key, []).append((r["controller"], r["seed"]))
    for r in rows:
        if r["source_controller"] or r["_frozen_body"] is None:
            continue
        b = r["_frozen_body"]
        matches = champs.get((r["env"], r["size"], b.tobytes(), b.shape), [])
        ctrls = {c for c, _ in matches}
        if len(ctrls) > 1:  # ambiguous: prefer the champions of the same seed
            ctrls = {c for c, s in matches if s == r["seed"]}
        if len(ctrls) == 1:
            r["source_controller"] = next(iter(ctrls))


def _tell_places_apart(rows: list[dict]) -> None:
    """Where experiment directories in different places share a name, or two of them give the
    same setting and group, add each one's place (the directory holding it) to its runs'
    ``experiment`` and ``group``: 'walker5-modular [runs/sig]', 'modular [runs/sig]'."""
    places: dict[tuple, set] = {}
    for r in rows:
        place = Path(r["path"]).parent.parent
        for key in (("experiment", r["experiment"]), ("group", r["setting"], r["group"])):
            places.setdefault(key, set()).add(place)
    for r in rows:
        place = Path(r["path"]).parent.parent
        mark = f"{PLACE_MARK}{_shown(place)}]"
        repeated = (len(places[("experiment", r["experiment"])]) > 1
                    or len(places[("group", r["setting"], r["group"])]) > 1)
        if repeated:
            r["experiment"] += mark
            r["group"] += mark


def _text_column(t: pd.DataFrame, col: str, path: Path) -> pd.Series:
    v = t[col]
    bad = v.isna() | (v.astype(str).str.strip() == "")
    if bad.any():
        raise TransferTableError(f"corrupt file {path}: empty {col!r} on line {int(bad.idxmax()) + 2}")
    return v.astype(str).str.strip()


def _number_column(t: pd.DataFrame, col: str, path: Path) -> pd.Series:
    v = pd.to_numeric(t[col], errors="coerce")
    bad = v.isna() & t[col].notna()
    if bad.any():
        raise TransferTableError(f"corrupt file {path}: {col!r} {t[col][bad].iloc[0]!r} is not a number "
                                 f"(line {int(bad.idxmax()) + 2})")
    return v.astype(float)


def read_transfer_table(path) -> pd.DataFrame:
    """The transfer rows (``target_env`` not ``env``) of one ``evaluate-*-on-*.csv`` table, with
    TRANSFER_EVALUATION_COLUMNS. TransferTableError (naming the file) when it cannot be read as
    CSV, lacks a column of TRANSFER_TABLE_REQUIRED, or holds an empty name or a non-numeric
    size / fitness where a row needs one."""
    path = Path(path)
    try:
        t = read_table(path)
    except TableReadError as exc:
        raise TransferTableError(f"unreadable file {path}: {exc.__cause__}") from exc
    missing = [c for c in TRANSFER_TABLE_REQUIRED if c not in t.columns]
    if missing:
        raise TransferTableError(f"corrupt file {path}: missing column(s) {', '.join(missing)}")
    # rows keep the file's index (row k of the data is line k + 2) until the end, for the messages
    t = t[t["target_env"].notna() & (t["target_env"].astype(str).str.strip() != "")].copy()
    for col in ("env", "target_env", "controller", "run_controller"):
        t[col] = _text_column(t, col, path)
    t = t[t["target_env"] != t["env"]].copy()
    size = _number_column(t, "size", path)
    if ((size % 1 != 0) | (size < 1) | size.isna()).any():
        raise TransferTableError(f"corrupt file {path}: 'size' must be a positive integer in every row")
    t["size"] = size.astype(int)
    t["fitness"] = _number_column(t, "fitness", path)
    t["evolved_fitness"] = (pd.to_numeric(t["evolved_fitness"], errors="coerce").astype(float)
                            if "evolved_fitness" in t.columns else np.nan)
    t["seed"] = (pd.to_numeric(t["seed"], errors="coerce").astype("Int64") if "seed" in t.columns
                 else pd.array([pd.NA] * len(t), dtype="Int64"))
    t["run_dir"] = t["run_dir"].astype(object).where(t["run_dir"].notna(), None) if "run_dir" in t.columns else None
    t["setting"] = [setting_name(e, n) for e, n in zip(t["env"], t["size"])]
    t["target_setting"] = [setting_name(e, n) for e, n in zip(t["target_env"], t["size"])]
    t["file"] = str(path)
    return t[TRANSFER_EVALUATION_COLUMNS].reset_index(drop=True)


def load_transfer_evaluations(paths, *, strict: bool = False) -> pd.DataFrame:
    """Every transfer row of the tables `discover_transfer_evaluations(paths)` finds, one frame
    (TRANSFER_EVALUATION_COLUMNS; empty when none). A damaged table is skipped with a warning
    naming the file (`strict`: its TransferTableError is raised)."""
    tables = []
    for f in discover_transfer_evaluations(paths):
        try:
            tables.append(read_transfer_table(f))
        except TransferTableError as exc:
            if strict:
                raise
            warnings.warn(f"skipping transfer table: {exc}", stacklevel=3)
    tables = [t for t in tables if len(t)]
    if not tables:
        return _no_transfer_evaluations()
    out = pd.concat(tables, ignore_index=True)
    return out.sort_values(["setting", "target_setting", "controller", "run_controller", "seed", "file"],
                           na_position="last").reset_index(drop=True)


def load_runs(paths, *, strict: bool = False) -> RunData:
    """Load every run directory at or below `paths` (see `discover_runs`) into a `RunData`.

    A directory with a missing or damaged file is skipped with a warning naming the file (or,
    when `strict`, its RunDirError is raised). Raises ValueError when no run could be loaded. When a retrain config does not
    name its source controller, the frozen body is matched against the co-optimisation
    champions found among the loaded runs; failing that its group is 'retrained'. The
    ``evaluate-*-on-*.csv`` tables below `paths` become ``transfer_evaluations`` (see
    `load_transfer_evaluations`; damaged ones handled the same way).
    """
    dirs = discover_runs(paths)
    rows, hists, problems = [], [], []
    for d in dirs:
        try:
            row, hist = _load_one(d)
        except RunDirError as exc:
            msg = f"skipping run directory {d}: {exc}"
            if strict:
                raise
            warnings.warn(msg, stacklevel=2)
            problems.append(msg)
            continue
        rows.append(row)
        hists.append(hist.assign(run=row["run"]))
    if not rows:
        raise ValueError("no run could be loaded: " + "; ".join(problems))
    _infer_sources(rows)
    for r in rows:
        if r["group"] is None:
            r["group"] = group_label(r["controller"], r["mode"], r["source_controller"],
                                     frozen_body=r["_frozen_body"] is not None)
        del r["_frozen_body"]
    _tell_places_apart(rows)
    runs = pd.DataFrame(rows, columns=RUN_COLUMNS)
    runs = runs.sort_values(["setting", "group", "seed", "run"], na_position="last").reset_index(drop=True)
    meta = runs[["run", "setting", "group", "controller", "mode", "seed"]]
    history = pd.concat(hists, ignore_index=True).merge(meta, on="run", how="left")
    lead = ["run", "setting", "group", "controller", "mode", "seed"]
    history = history[lead + [c for c in history.columns if c not in lead]]
    history = history.sort_values(["run", "generation"]).reset_index(drop=True)
    evaluations = load_transfer_evaluations(paths, strict=strict)
    other = discover_other_runs(paths)
    if len(other):
        log.info("not evolution runs, left out: %s", describe_other_runs(other))
    log.info("loaded %d runs (%d history rows) and %d transfer evaluations from %s", len(runs), len(history),
             len(evaluations), paths)
    return RunData(runs, history, evaluations, other)


def as_run_data(data) -> RunData:
    """`data` if it is already a RunData, else `load_runs(data)` (a path or list of paths)."""
    if isinstance(data, RunData):
        return data
    if isinstance(data, tuple) and len(data) == 2 and all(isinstance(x, pd.DataFrame) for x in data):
        return RunData(*data)
    return load_runs(data)


__all__ = [
    "RunData", "discover_runs", "load_runs", "as_run_data", "group_label", "source_controller_of",
    "discover_transfer_evaluations", "read_transfer_table", "load_transfer_evaluations",
    "TransferTableError", "TRANSFER_EVALUATION_COLUMNS",
    "setting_name", "order_settings", "order_groups", "COOPT_GROUPS", "base_group", "PLACE_MARK",
    "discover_other_runs", "describe_other_runs", "other_kind", "OTHER_KIND_NAMES",
]
