"""Run directory: config.json, history.parquet, champion.json/.pt and an atomic checkpoint/.

Layout of one run directory::

    config.json         every parameter of the run (seed, body for retrain) + taichi_vox version
    history.parquet     one row per generation 0..g: generation, best_fitness, median_fitness,
                        best_age, best_id, evaluations (cumulative), wall_time (cumulative s)
    champion.json       best individual ever evaluated: body, fitness, generation, id, seed
    champion.pt         its weight row (1-D float64 tensor; shape (0,) for the fixed controller)
    checkpoint/
        state.json      generation, next_id, evaluations, wall_time, numpy bit-generator state,
                        champion record, sha256 of the other files
        population.npz  bodies (P, s, s) int64, fitness (P,) float64, ages (P,), ids (P,) int64
        weights.pt      population weights (P, n_params) float64
        torch_rng.pt    torch.Generator.get_state() (uint8 tensor)
        champion_weights.pt

Every file is written to a temporary name and renamed into place. The checkpoint directory is
written whole as checkpoint.tmp/, then swapped in (checkpoint -> checkpoint.old,
checkpoint.tmp -> checkpoint, checkpoint.old deleted), so a complete checkpoint always exists
under checkpoint/ or checkpoint.old/.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from .config import RESUMABLE_KEYS

FORMAT_VERSION = 1
HISTORY_COLUMNS = {
    "generation": "int64",
    "best_fitness": "float64",
    "median_fitness": "float64",
    "best_age": "int64",
    "best_id": "int64",
    "evaluations": "int64",
    "wall_time": "float64",
}
CHECKPOINT_FILES = ("population.npz", "weights.pt", "torch_rng.pt", "champion_weights.pt")


class CheckpointError(ValueError):
    """A checkpoint or history file is missing pieces, unreadable or inconsistent."""


@dataclass
class Champion:
    """Best individual ever evaluated in a run."""

    body: np.ndarray
    weights: torch.Tensor  # 1-D
    fitness: float
    generation: int
    id: int


@dataclass
class RunState:
    """Everything needed to continue a run exactly."""

    generation: int
    bodies: np.ndarray  # (P, s, s) int64
    weights: torch.Tensor  # (P, n_params) float64
    fitness: np.ndarray  # (P,)
    ages: np.ndarray  # (P,)
    ids: np.ndarray  # (P,)
    next_id: int
    evaluations: int
    wall_time: float
    np_state: dict  # numpy bit_generator.state
    torch_state: torch.Tensor  # torch.Generator.get_state()
    champion: Champion


# ---------------------------------------------------------------- atomic file writes

def run_dirs_below(root, marker: str) -> list[Path]:
    """Run directories at or below `root` (a directory holding config.json and `marker`), sorted."""
    root = Path(root)
    if not root.is_dir():
        return []
    return [cfg.parent for cfg in sorted(root.rglob("config.json"))
            if cfg.is_file() and (cfg.parent / marker).is_file()]


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write `data` to `path` via a temporary file in the same directory and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def atomic_write_json(path, obj) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def _torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


# ---------------------------------------------------------------- config.json

def read_json(path) -> dict:
    path = Path(path)
    try:
        with open(path) as fh:
            obj = json.load(fh)
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"cannot read {path}: {exc}") from exc
    if not isinstance(obj, dict):
        raise CheckpointError(f"cannot read {path}: expected a JSON object")
    return obj


def config_differences(stored: dict, wanted: dict) -> list[str]:
    """Human-readable differences between two run configs, ignoring RESUMABLE_KEYS."""
    keys = (set(stored) | set(wanted)) - set(RESUMABLE_KEYS) - {"format"}
    out = []
    for k in sorted(keys):
        a, b = stored.get(k, "<missing>"), wanted.get(k, "<missing>")
        if a != b:
            out.append(f"{k}: stored {a!r}, requested {b!r}")
    return out


def inspect_run_dir(run_dir, run_config: dict) -> RunState | None:
    """Check (read-only) that `run_dir` may hold this run; return its checkpoint or None.

    A missing or empty directory is fine (None: start afresh). A non-empty directory must hold
    a config.json equal to `run_config` (except RESUMABLE_KEYS), otherwise ValueError: nothing
    is ever overwritten in a directory that belongs to another configuration. Without a
    checkpoint yet, the run starts afresh.
    """
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"run directory {run_dir} exists and is not a directory")
    if not run_dir.exists() or not any(run_dir.iterdir()):
        return None
    cfg_path = run_dir / "config.json"
    if not cfg_path.exists():
        raise ValueError(
            f"refusing to use non-empty directory {run_dir}: it has no config.json, so it is not "
            "a run directory of this configuration (choose an empty or new directory)"
        )
    diffs = config_differences(read_json(cfg_path), run_config)
    if diffs:
        raise ValueError(
            f"refusing to reuse {run_dir}: it holds a run with a different configuration ("
            + "; ".join(diffs) + "). Use another output directory."
        )
    return load_checkpoint(run_dir)


def write_run_config(run_dir, run_config: dict) -> None:
    """Create `run_dir` if needed and write config.json (keeping the larger `generations`)."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    cfg_path = run_dir / "config.json"
    merged = dict(run_config)
    if cfg_path.exists():
        stored = read_json(cfg_path)
        merged["generations"] = max(int(stored.get("generations", 0)), int(run_config["generations"]))
    atomic_write_json(cfg_path, merged)


# ---------------------------------------------------------------- checkpoint

def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def save_checkpoint(run_dir, state: RunState) -> None:
    """Write `state` as checkpoint/ atomically (temporary directory, then swap)."""
    run_dir = Path(run_dir)
    tmp, final, old = run_dir / "checkpoint.tmp", run_dir / "checkpoint", run_dir / "checkpoint.old"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    blobs = {
        "population.npz": _npz_bytes(
            bodies=np.asarray(state.bodies, dtype=np.int64),
            fitness=np.asarray(state.fitness, dtype=np.float64),
            ages=np.asarray(state.ages, dtype=np.int64),
            ids=np.asarray(state.ids, dtype=np.int64),
        ),
        "weights.pt": _torch_bytes(state.weights.detach().cpu().contiguous()),
        "torch_rng.pt": _torch_bytes(state.torch_state.clone()),
        "champion_weights.pt": _torch_bytes(state.champion.weights.detach().cpu().contiguous()),
    }
    for name, data in blobs.items():
        atomic_write_bytes(tmp / name, data)
    ch = state.champion
    meta = {
        "format": FORMAT_VERSION,
        "generation": int(state.generation),
        "next_id": int(state.next_id),
        "evaluations": int(state.evaluations),
        "wall_time": float(state.wall_time),
        "numpy_bit_generator_state": state.np_state,
        "champion": {
            "body": np.asarray(ch.body).tolist(),
            "fitness": float(ch.fitness),
            "generation": int(ch.generation),
            "id": int(ch.id),
        },
        "sha256": {name: _sha256(data) for name, data in blobs.items()},
    }
    atomic_write_json(tmp / "state.json", meta)
    if final.exists():
        if old.exists():
            shutil.rmtree(old)
        os.replace(final, old)
    os.replace(tmp, final)
    _fsync_dir(run_dir)
    if old.exists():
        shutil.rmtree(old)


def _load_torch(path: Path):
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"corrupt checkpoint file {path}: {exc}") from exc


def load_checkpoint(run_dir) -> RunState | None:
    """Read checkpoint/ (or checkpoint.old/ left by an interrupted swap); None if there is none.

    Raises CheckpointError (a ValueError) naming the file when anything is missing or corrupt.
    """
    run_dir = Path(run_dir)
    ck = run_dir / "checkpoint"
    if not ck.exists() and (run_dir / "checkpoint.old").exists():
        ck = run_dir / "checkpoint.old"
    if not ck.exists():
        return None
    state_path = ck / "state.json"
    if not state_path.exists():
        raise CheckpointError(f"corrupt checkpoint: {state_path} is missing")
    meta = read_json(state_path)
    try:
        sums = meta["sha256"]
        generation = int(meta["generation"])
        next_id = int(meta["next_id"])
        evaluations = int(meta["evaluations"])
        wall_time = float(meta["wall_time"])
        np_state = meta["numpy_bit_generator_state"]
        champ = meta["champion"]
        champ_body = np.asarray(champ["body"], dtype=np.int64)
        champ_fit, champ_gen, champ_id = float(champ["fitness"]), int(champ["generation"]), int(champ["id"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"corrupt checkpoint file {state_path}: missing or bad field {exc}") from exc
    for name in CHECKPOINT_FILES:
        path = ck / name
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise CheckpointError(f"corrupt checkpoint: cannot read {path}: {exc}") from exc
        if _sha256(data) != sums.get(name):
            raise CheckpointError(f"corrupt checkpoint file {path}: checksum mismatch")
    pop_path = ck / "population.npz"
    try:
        with np.load(pop_path, allow_pickle=False) as z:
            bodies, fitness = z["bodies"].astype(np.int64), z["fitness"].astype(np.float64)
            ages, ids = z["ages"].astype(np.int64), z["ids"].astype(np.int64)
    except Exception as exc:
        raise CheckpointError(f"corrupt checkpoint file {pop_path}: {exc}") from exc
    weights = _load_torch(ck / "weights.pt")
    torch_state = _load_torch(ck / "torch_rng.pt")
    champ_w = _load_torch(ck / "champion_weights.pt")
    n = len(fitness)
    if not (bodies.ndim == 3 and len(bodies) == len(ages) == len(ids) == n):
        raise CheckpointError(f"corrupt checkpoint file {pop_path}: inconsistent array shapes")
    if not (isinstance(weights, torch.Tensor) and weights.ndim == 2 and weights.shape[0] == n):
        raise CheckpointError(f"corrupt checkpoint file {ck / 'weights.pt'}: expected ({n}, P) tensor")
    if not isinstance(torch_state, torch.Tensor) or not isinstance(champ_w, torch.Tensor):
        raise CheckpointError(f"corrupt checkpoint in {ck}: RNG state or champion weights not tensors")
    try:
        np.random.Generator(getattr(np.random, np_state["bit_generator"])()).bit_generator.state = np_state
    except Exception as exc:
        raise CheckpointError(f"corrupt checkpoint file {state_path}: bad numpy RNG state ({exc})") from exc
    return RunState(
        generation=generation, bodies=bodies, weights=weights.to(torch.float64), fitness=fitness,
        ages=ages, ids=ids, next_id=next_id, evaluations=evaluations, wall_time=wall_time,
        np_state=np_state, torch_state=torch_state,
        champion=Champion(champ_body, champ_w.to(torch.float64), champ_fit, champ_gen, champ_id),
    )


# ---------------------------------------------------------------- history and champion

def history_frame(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=list(HISTORY_COLUMNS))
    return df.astype(HISTORY_COLUMNS)


def write_history(run_dir, rows: list[dict]) -> None:
    buf = io.BytesIO()
    history_frame(rows).to_parquet(buf, index=False)
    atomic_write_bytes(Path(run_dir) / "history.parquet", buf.getvalue())


def read_history(run_dir, upto_generation: int) -> list[dict]:
    """Rows of history.parquet for generations 0..upto_generation (later rows are dropped)."""
    path = Path(run_dir) / "history.parquet"
    try:
        df = pd.read_parquet(path)
    except Exception as exc:
        raise CheckpointError(f"cannot read {path} to resume the run: {exc}") from exc
    missing = set(HISTORY_COLUMNS) - set(df.columns)
    if missing:
        raise CheckpointError(f"corrupt history file {path}: missing columns {sorted(missing)}")
    df = df[df["generation"] <= upto_generation].sort_values("generation")
    if df["generation"].tolist() != list(range(upto_generation + 1)):
        raise CheckpointError(
            f"corrupt history file {path}: expected one row for each generation 0..{upto_generation}"
        )
    return history_frame(df.to_dict("records")).to_dict("records")


def write_champion(run_dir, champion: Champion, extra: dict | None = None) -> None:
    run_dir = Path(run_dir)
    record = {
        "body": np.asarray(champion.body).tolist(),
        "fitness": float(champion.fitness),
        "generation": int(champion.generation),
        "id": int(champion.id),
    }
    record.update(extra or {})
    atomic_write_bytes(run_dir / "champion.pt", _torch_bytes(champion.weights.detach().cpu().contiguous()))
    atomic_write_json(run_dir / "champion.json", record)
