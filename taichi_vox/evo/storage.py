"""Run directories: `RunDir` is the only code that reads or writes their files.

Layout of one run directory (format 1)::

    config.json         every parameter of the run (seed, body for retrain) + taichi_vox version
    history.parquet     one row per generation 0..g: generation, best_fitness, median_fitness,
                        best_age, best_id, evaluations (cumulative), wall_time (cumulative s),
                        then the population's diversity (DIVERSITY_COLUMNS, see below)
    champion.json       best individual ever evaluated: body, fitness, generation, id, seed and
                        experiment ('walker5-fixed'; files written before RunDir name it 'setting')
    champion.pt         its weight row (1-D float64 tensor; shape (0,) for the fixed controller)
    checkpoint/
        state.json      generation, next_id, evaluations, wall_time, numpy bit-generator state,
                        champion record, sha256 of the other files
        population.npz  bodies (P, s, s) int64, fitness (P,) float64, ages (P,), ids (P,) int64
        weights.pt      population weights (P, n_params) float64
        torch_rng.pt    torch.Generator.get_state() (uint8 tensor)
        champion_weights.pt
        strategy.npz    only for strategies that keep more than a population (map-elites: the
                        archive's cells; ga: the bodies seen so far), with state.json's "strategy"
                        (`evo.strategies`); AFPO's checkpoints hold neither, as before
    writer.lock         only while a process writes the run: its host and PID (`taichi_vox.durable`)

Every file is written to a temporary name and renamed into place (`taichi_vox.durable`, which
also refuses the write of a process whose writer lock was taken over). The checkpoint directory is
written whole as checkpoint.tmp/, then swapped in (checkpoint -> checkpoint.old,
checkpoint.tmp -> checkpoint, checkpoint.old deleted), so a complete checkpoint always exists
under checkpoint/ or checkpoint.old/. A write that fails (a full disk, a read-only or forbidden
directory) raises `RunDirWriteError` naming the file and the cause; the temporary file is removed
and the previous version, and the last complete checkpoint, stay as they were, so rerunning the
same command once the disk has room resumes exactly.

Diversity columns (`taichi_vox.evo.diversity` defines them): mean_hamming, distinct_bodies,
material_entropy, oldest_front_age, all float64 so that NaN can mean "not recorded". Runs
written before they existed (taichi_vox <= 0.1.x, same format 1) have no such columns:
`read_history` returns them as NaN, so such runs load, resume and draw as before. A resumed
old run keeps NaN in the rows it had and records the columns from the first generation it
computes after resuming (the populations of the earlier generations are not stored, so they
are not back-filled).

A file that is missing, unreadable or inconsistent raises `RunDirError` (a ValueError) whose
message names the file; nothing is read as None in its place.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from ..durable import (LockTakenOverError, RunDirWriteError, RunLock, RunLockedError, atomic_write, check_writer,
                       fsync_dir, make_dirs, writing)
from .config import NEWER_KEY_DEFAULTS, RESUMABLE_KEYS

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
# Optional: absent from runs written before diversity tracking (read back as NaN there).
DIVERSITY_COLUMNS = {
    "mean_hamming": "float64",
    "distinct_bodies": "float64",
    "material_entropy": "float64",
    "oldest_front_age": "float64",
}
ALL_HISTORY_COLUMNS = {**HISTORY_COLUMNS, **DIVERSITY_COLUMNS}
CHECKPOINT_FILES = ("population.npz", "weights.pt", "torch_rng.pt", "champion_weights.pt")
STRATEGY_FILE = "strategy.npz"  # only in checkpoints of strategies that keep more than a population


class RunDirError(ValueError):
    """A run-directory file is missing, unreadable or inconsistent (the message names it)."""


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
    # What a search strategy keeps beyond the population (`evo.strategies`): JSON-able values and
    # named arrays, stored as state.json's "strategy" and checkpoint/strategy.npz only when not
    # empty, so AFPO's checkpoints are exactly as before (format 1 either way).
    strategy_meta: dict = field(default_factory=dict)
    strategy_arrays: dict = field(default_factory=dict)


def history_frame(rows) -> pd.DataFrame:
    """History rows (a list of dicts, a dict of columns or a DataFrame) as a frame with the
    format's columns and dtypes.

    Every column of HISTORY_COLUMNS must be there; a diversity column a row lacks is NaN. A
    strategy's own columns (map-elites: archive_coverage, qd_score) follow as float64.
    """
    if isinstance(rows, (pd.DataFrame, dict)):
        first = rows.keys()  # a frame's or a dict's column names
    else:
        first = rows[0] if len(rows) else {}
    extra = [c for c in first if c not in ALL_HISTORY_COLUMNS]
    df = pd.DataFrame(rows, columns=list(ALL_HISTORY_COLUMNS) + extra)
    return df.astype({**ALL_HISTORY_COLUMNS, **{c: "float64" for c in extra}})


def config_differences(stored: dict, wanted: dict) -> list[str]:
    """Human-readable differences between two run configs, ignoring RESUMABLE_KEYS."""
    keys = (set(stored) | set(wanted)) - set(RESUMABLE_KEYS) - {"format"}
    out = []
    for k in sorted(keys):  # a key newer than the stored run reads as its default (algorithm: afpo)
        a, b = stored.get(k, NEWER_KEY_DEFAULTS.get(k, "<missing>")), wanted.get(k, "<missing>")
        if a != b:
            out.append(f"{k}: stored {a!r}, requested {b!r}")
    return out


# ---------------------------------------------------------------- bytes in and out

def table_lock_file(path) -> Path:
    """The writer lock file of one results table, beside it: TABLE.lock."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


def write_table(path, table: pd.DataFrame) -> None:
    """A results table (evaluate-*.csv) as CSV, atomically; its directory is created. Refused
    (LockTakenOverError) when another process holds the table's lock (`lock_table`)."""
    path = Path(path)
    make_dirs(path.parent)
    atomic_write(path, table.to_csv(index=False).encode(), lock_file=table_lock_file(path))


EVALUATE_TABLE_PATTERN = "evaluate-*-on-*.csv"  # tables of champions scored in another task


def evaluate_table_path(source, controller: str, env: str | None = None) -> Path:
    """Where `tvox evaluate` writes the table of `controller` scoring the champions below
    `source`: ``evaluate-{controller}.csv``, or ``evaluate-{controller}-on-{env}.csv`` in another
    task (the grid's stage 3 writes ``evaluate/fixed-on-modular.csv`` through `write_table` too)."""
    return Path(source) / (f"evaluate-{controller}" + (f"-on-{env}" if env else "") + ".csv")


class TableReadError(ValueError):
    """A results table cannot be read (the message names the file and why)."""


def read_table(path) -> pd.DataFrame:
    """A results table that `write_table` wrote; TableReadError naming the file when it is
    missing, empty or not CSV."""
    path = Path(path)
    try:
        return pd.read_csv(path)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError) as exc:  # EmptyDataError too
        raise TableReadError(f"cannot read the table {path}: {exc}") from exc


def _json_bytes(obj) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode()


def _torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _parquet_bytes(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _read_bytes(path: Path) -> bytes:
    if not path.is_file():
        raise RunDirError(f"{path} is missing")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise RunDirError(f"cannot read {path}: {exc}") from exc


def _read_json(path: Path) -> dict:
    data = _read_bytes(path)
    try:
        obj = json.loads(data)
    except ValueError as exc:
        raise RunDirError(f"cannot read {path}: {exc}") from exc
    if not isinstance(obj, dict):
        raise RunDirError(f"cannot read {path}: expected a JSON object")
    return obj


def _read_tensor(path: Path, data: bytes | None = None) -> torch.Tensor:
    data = _read_bytes(path) if data is None else data
    try:
        obj = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise RunDirError(f"corrupt file {path}: {exc}") from exc
    if not isinstance(obj, torch.Tensor):
        raise RunDirError(f"corrupt file {path}: expected a tensor, found {type(obj).__name__}")
    return obj


def _champion_record(ch: Champion) -> dict:
    """champion.json's fields (and the checkpoint's copy of them) for `ch`."""
    return {"body": np.asarray(ch.body).tolist(), "fitness": float(ch.fitness),
            "generation": int(ch.generation), "id": int(ch.id)}


def _champion_of(record: dict, weights: torch.Tensor, path: Path) -> Champion:
    try:
        body = np.asarray(record["body"], dtype=np.int64)
        ch = Champion(body, weights, float(record["fitness"]), int(record["generation"]), int(record["id"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise RunDirError(f"corrupt file {path}: missing or bad champion field {exc}") from exc
    if body.ndim != 2 or not body.size:
        raise RunDirError(f"corrupt file {path}: champion body of shape {body.shape} is not a matrix")
    return ch


# ---------------------------------------------------------------- the run directory

class RunDir:
    """One run directory (see the module docstring for its files).

    Reading methods raise RunDirError naming the file that is missing or damaged; writing
    methods write atomically.
    """

    CONFIG = "config.json"
    HISTORY = "history.parquet"
    CHAMPION = "champion.json"
    CHAMPION_WEIGHTS = "champion.pt"
    CHECKPOINT = "checkpoint"
    LOCK = "writer.lock"

    def __init__(self, path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, RunDir) and self.path == other.path

    def __hash__(self) -> int:
        return hash(self.path)

    def file(self, name: str) -> Path:
        return self.path / name

    def has(self, name: str) -> bool:
        """Whether the run's file `name` (e.g. RunDir.CHAMPION) exists."""
        return self.file(name).is_file()

    @classmethod
    def below(cls, root, marker: str) -> list["RunDir"]:
        """Run directories at or below `root` holding config.json and the file `marker`, sorted."""
        root = Path(root)
        if not root.is_dir():
            return []
        return [cls(cfg.parent) for cfg in sorted(root.rglob(cls.CONFIG))
                if cfg.is_file() and (cfg.parent / marker).is_file()]

    # ------------------------------------------------------------ config.json

    def read_config(self) -> dict:
        return _read_json(self.file(self.CONFIG))

    def lock(self, wait_s: float = 0.0) -> RunLock:
        """This run's writer lock (a context manager; see `taichi_vox.durable` for who may take it over)."""
        return RunLock(self.file(self.LOCK), what="run", wait_s=wait_s)

    def _write(self, path: Path, data: bytes) -> None:
        """One file of this run, atomically; refused (LockTakenOverError) once another process
        has taken this run's writer lock over."""
        atomic_write(path, data, lock_file=self.file(self.LOCK))

    def write_config(self, config: dict) -> None:
        """Create the directory if needed and write config.json as given."""
        make_dirs(self.path)
        self._write(self.file(self.CONFIG), _json_bytes(config))

    def open_run(self, run_config: dict) -> RunState | None:
        """Check (read-only) that this directory may hold this run; return its checkpoint or None.

        A missing or empty directory is fine (None: start afresh). A non-empty directory must
        hold a config.json equal to `run_config` (except RESUMABLE_KEYS), otherwise ValueError:
        nothing is ever overwritten in a directory that belongs to another configuration.
        Without a checkpoint yet, the run starts afresh.
        """
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"run directory {self.path} exists and is not a directory")
        if not self.path.exists() or not any(p.name != self.LOCK for p in self.path.iterdir()):
            return None
        if not self.file(self.CONFIG).exists():
            raise ValueError(
                f"refusing to use non-empty directory {self.path}: it has no config.json, so it is "
                "not a run directory of this configuration (choose an empty or new directory)"
            )
        diffs = config_differences(self.read_config(), run_config)
        if diffs:
            raise ValueError(
                f"refusing to reuse {self.path}: it holds a run with a different configuration ("
                + "; ".join(diffs) + "). Use another output directory."
            )
        return self.load_checkpoint()

    def write_run_config(self, run_config: dict) -> None:
        """Write config.json for a run that starts or resumes (keeping the larger `generations`)."""
        merged = dict(run_config)
        if self.file(self.CONFIG).exists():
            stored = self.read_config()
            merged["generations"] = max(int(stored.get("generations", 0)), int(run_config["generations"]))
        self.write_config(merged)

    # ------------------------------------------------------------ history.parquet

    def read_history(self, upto_generation: int | None = None) -> pd.DataFrame:
        """Rows for generations 0..upto_generation (default: every row), one per generation."""
        path = self.file(self.HISTORY)
        df = _read_parquet(path, HISTORY_COLUMNS, "history")
        if upto_generation is not None:
            df = df[df["generation"] <= upto_generation]
        df = df.sort_values("generation")
        last = len(df) - 1 if upto_generation is None else upto_generation
        if df["generation"].tolist() != list(range(last + 1)):
            raise RunDirError(f"corrupt history file {path}: expected one row for each generation 0..{last}")
        for c in DIVERSITY_COLUMNS:  # a run written before diversity tracking: not recorded
            if c not in df.columns:
                df[c] = np.nan
        extra = [c for c in df.columns if c not in ALL_HISTORY_COLUMNS]  # kept for readers that know them
        return df[list(ALL_HISTORY_COLUMNS) + extra].astype(ALL_HISTORY_COLUMNS).reset_index(drop=True)

    def write_history(self, rows) -> None:
        self._write(self.file(self.HISTORY), _parquet_bytes(history_frame(rows)))

    # ------------------------------------------------------------ champion.json + champion.pt

    def read_champion(self) -> Champion:
        """The champion (champion.json with its weight row from champion.pt)."""
        path = self.file(self.CHAMPION)
        record = _read_json(path)
        wpath = self.file(self.CHAMPION_WEIGHTS)
        weights = _read_tensor(wpath)
        if weights.ndim != 1:
            raise RunDirError(f"corrupt file {wpath}: expected a 1-D weight row, found shape {tuple(weights.shape)}")
        return _champion_of(record, weights.to(torch.float64), path)

    def write_champion(self, champion: Champion, extra: dict | None = None) -> None:
        record = _champion_record(champion)
        record.update(extra or {})
        self._write(self.file(self.CHAMPION_WEIGHTS), _torch_bytes(champion.weights.detach().cpu().contiguous()))
        self._write(self.file(self.CHAMPION), _json_bytes(record))

    # ------------------------------------------------------------ checkpoint/

    def save_checkpoint(self, state: RunState) -> None:
        """Write `state` as checkpoint/ atomically (temporary directory, then swap)."""
        tmp, final, old = (self.path / f"{self.CHECKPOINT}.tmp", self.path / self.CHECKPOINT,
                           self.path / f"{self.CHECKPOINT}.old")
        check_writer(self.file(self.LOCK), final)  # before checkpoint.tmp/ is touched
        with writing(final, tmp):
            self._write_checkpoint(state, tmp, final, old)

    def _write_checkpoint(self, state: RunState, tmp: Path, final: Path, old: Path) -> None:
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
        if state.strategy_arrays:
            blobs[STRATEGY_FILE] = _npz_bytes(**{k: np.asarray(v) for k, v in state.strategy_arrays.items()})
        for name, data in blobs.items():
            self._write(tmp / name, data)
        meta = {
            "format": FORMAT_VERSION,
            "generation": int(state.generation),
            "next_id": int(state.next_id),
            "evaluations": int(state.evaluations),
            "wall_time": float(state.wall_time),
            "numpy_bit_generator_state": state.np_state,
            "champion": _champion_record(state.champion),
            "sha256": {name: _sha256(data) for name, data in blobs.items()},
        }
        if state.strategy_meta:
            meta["strategy"] = state.strategy_meta
        self._write(tmp / "state.json", _json_bytes(meta))
        check_writer(self.file(self.LOCK), final)  # the swap is a write too
        if final.exists():
            if old.exists():
                shutil.rmtree(old)
            os.replace(final, old)
        os.replace(tmp, final)
        fsync_dir(self.path)
        if old.exists():
            shutil.rmtree(old)

    def load_checkpoint(self) -> RunState | None:
        """Read checkpoint/ (or checkpoint.old/ left by an interrupted swap); None if there is none."""
        ck = self.path / self.CHECKPOINT
        if not ck.exists() and (self.path / f"{self.CHECKPOINT}.old").exists():
            ck = self.path / f"{self.CHECKPOINT}.old"
        if not ck.exists():
            return None
        state_path = ck / "state.json"
        meta = _read_json(state_path)
        try:
            sums = meta["sha256"]
            generation, next_id = int(meta["generation"]), int(meta["next_id"])
            evaluations, wall_time = int(meta["evaluations"]), float(meta["wall_time"])
            np_state = meta["numpy_bit_generator_state"]
            champ = meta["champion"]
        except (KeyError, TypeError, ValueError) as exc:
            raise RunDirError(f"corrupt checkpoint file {state_path}: missing or bad field {exc}") from exc
        blobs = {}
        for name in CHECKPOINT_FILES + ((STRATEGY_FILE,) if STRATEGY_FILE in sums else ()):
            blobs[name] = _read_bytes(ck / name)
            if _sha256(blobs[name]) != sums.get(name):
                raise RunDirError(f"corrupt checkpoint file {ck / name}: checksum mismatch")
        pop_path = ck / "population.npz"
        try:
            with np.load(io.BytesIO(blobs["population.npz"]), allow_pickle=False) as z:
                bodies, fitness = z["bodies"].astype(np.int64), z["fitness"].astype(np.float64)
                ages, ids = z["ages"].astype(np.int64), z["ids"].astype(np.int64)
        except Exception as exc:
            raise RunDirError(f"corrupt checkpoint file {pop_path}: {exc}") from exc
        weights = _read_tensor(ck / "weights.pt", blobs["weights.pt"])
        torch_state = _read_tensor(ck / "torch_rng.pt", blobs["torch_rng.pt"])
        champ_w = _read_tensor(ck / "champion_weights.pt", blobs["champion_weights.pt"])
        n = len(fitness)
        if not (bodies.ndim == 3 and len(bodies) == len(ages) == len(ids) == n):
            raise RunDirError(f"corrupt checkpoint file {pop_path}: inconsistent array shapes")
        if not (weights.ndim == 2 and weights.shape[0] == n):
            raise RunDirError(f"corrupt checkpoint file {ck / 'weights.pt'}: expected ({n}, P) tensor")
        try:
            np.random.Generator(getattr(np.random, np_state["bit_generator"])()).bit_generator.state = np_state
        except Exception as exc:
            raise RunDirError(f"corrupt checkpoint file {state_path}: bad numpy RNG state ({exc})") from exc
        strategy_arrays = {}
        if STRATEGY_FILE in blobs:
            try:
                with np.load(io.BytesIO(blobs[STRATEGY_FILE]), allow_pickle=False) as z:
                    strategy_arrays = {k: z[k] for k in z.files}
            except Exception as exc:
                raise RunDirError(f"corrupt checkpoint file {ck / STRATEGY_FILE}: {exc}") from exc
        strategy_meta = meta.get("strategy", {})
        if not isinstance(strategy_meta, dict):
            raise RunDirError(f"corrupt checkpoint file {state_path}: 'strategy' is not an object")
        return RunState(
            generation=generation, bodies=bodies, weights=weights.to(torch.float64), fitness=fitness,
            ages=ages, ids=ids, next_id=next_id, evaluations=evaluations, wall_time=wall_time,
            np_state=np_state, torch_state=torch_state,
            champion=_champion_of(champ, champ_w.to(torch.float64), state_path),
            strategy_meta=strategy_meta, strategy_arrays=strategy_arrays,
        )


@contextmanager
def lock_run_dirs(paths, wait_s: float = 0.0):
    """Hold the writer lock of every run directory in `paths` (RunLockedError naming the holder
    of the first one that is taken; those already taken are released)."""
    with ExitStack() as stack:
        for p in sorted({Path(p).resolve() for p in paths}):
            stack.enter_context(RunDir(p).lock(wait_s=wait_s))
        yield


def lock_dir(path, what: str) -> RunLock:
    """The writer lock of a directory that is not one run (a grid: `what`='grid')."""
    return RunLock(Path(path) / RunDir.LOCK, what=what)


def lock_table(path) -> RunLock:
    """The writer lock of one results table, a file beside it: TABLE.lock."""
    return RunLock(table_lock_file(path), what="table")


# ---------------------------------------------------------------- landscape directories

LANDSCAPE_COLUMNS = {"body_id": "int64", "generation": "int64", "best_fitness": "float64"}


class LandscapeDir:
    """A `tvox landscape` directory (`evo.landscape`): the only code that reads or writes it::

        landscape.json           the plan (compared on rerun: another plan is refused)
        chunks/chunk-00012.parquet   one finished chunk: LANDSCAPE_COLUMNS, one row per body and
                                 generation 0..G (best fitness of the survivors, +5-shifted R)
        work/chunk-00012/body{id}/   an unfinished chunk's run directories (`RunDir`, resumable);
                                 deleted once its parquet is written
        landscape.parquet        every chunk, sorted by body_id and generation, once all are done

    Shards of one plan may share the directory: each writes only its own chunks.
    """

    PLAN = "landscape.json"
    MERGED = "landscape.parquet"

    def __init__(self, path):
        self.path = Path(path)

    def chunk_path(self, chunk: int) -> Path:
        return self.path / "chunks" / f"chunk-{int(chunk):05d}.parquet"

    def work_dir(self, chunk: int) -> Path:
        return self.path / "work" / f"chunk-{int(chunk):05d}"

    def chunk_lock_file(self, chunk: int) -> Path:
        """The lock of one chunk's writer (`evo.landscape` holds it while it runs the chunk)."""
        return self.work_dir(chunk) / RunDir.LOCK

    def has_chunk(self, chunk: int) -> bool:
        return self.chunk_path(chunk).is_file()

    def has_merged(self) -> bool:
        return (self.path / self.MERGED).is_file()

    def remove_empty_work(self) -> None:
        """Delete work/ once no chunk is left in it."""
        work = self.path / "work"
        if work.is_dir() and not any(work.iterdir()):
            work.rmdir()

    def read_plan(self) -> dict:
        return _read_json(self.path / self.PLAN)

    def open(self, plan: dict) -> None:
        """Check (read-only) that this directory is empty, new or holds the same plan."""
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"landscape directory {self.path} exists and is not a directory")
        if not self.path.exists() or not any(self.path.iterdir()):
            return
        if not (self.path / self.PLAN).is_file():
            raise ValueError(f"refusing to use non-empty directory {self.path}: it holds no {self.PLAN} "
                             "(choose an empty or new directory)")
        stored = self.read_plan()
        diffs = [f"{k}: stored {stored.get(k, '<missing>')!r}, requested {plan.get(k, '<missing>')!r}"
                 for k in sorted(set(stored) | set(plan)) if stored.get(k, "<missing>") != plan.get(k, "<missing>")]
        if diffs:
            raise ValueError(f"refusing to reuse {self.path}: it holds a landscape with another plan ("
                             + "; ".join(diffs) + "). Use another output directory.")

    def write_plan(self, plan: dict) -> None:
        make_dirs(self.path / "chunks")
        atomic_write(self.path / self.PLAN, _json_bytes(plan))

    def write_chunk(self, chunk: int, frame: pd.DataFrame) -> None:
        """One finished chunk's rows, atomically (a reader sees the whole file or none); refused
        (LockTakenOverError) when another process holds the chunk's lock (`chunk_lock_file`)."""
        path = self.chunk_path(chunk)
        make_dirs(path.parent)
        atomic_write(path, _parquet_bytes(frame[list(LANDSCAPE_COLUMNS)].astype(LANDSCAPE_COLUMNS)),
                     lock_file=self.chunk_lock_file(chunk))

    def read_chunk(self, chunk: int) -> pd.DataFrame:
        return _read_landscape_table(self.chunk_path(chunk))

    def write_merged(self, chunks) -> None:
        frame = pd.concat([self.read_chunk(c) for c in chunks], ignore_index=True)
        frame = frame.sort_values(["body_id", "generation"], kind="stable").reset_index(drop=True)
        atomic_write(self.path / self.MERGED, _parquet_bytes(frame))

    def read(self) -> pd.DataFrame:
        """Every finished body: landscape.parquet when written, else the finished chunks."""
        if self.has_merged():
            return _read_landscape_table(self.path / self.MERGED)
        parts = [_read_landscape_table(p) for p in sorted((self.path / "chunks").glob("chunk-*.parquet"))]
        if not parts:
            raise RunDirError(f"{self.path} holds no finished landscape chunk")
        frame = pd.concat(parts, ignore_index=True)
        return frame.sort_values(["body_id", "generation"], kind="stable").reset_index(drop=True)


def _read_parquet(path: Path, required, kind: str) -> pd.DataFrame:
    """A parquet file holding at least the `required` columns (RunDirError naming the file)."""
    data = _read_bytes(path)
    try:
        df = pd.read_parquet(io.BytesIO(data))
    except Exception as exc:
        raise RunDirError(f"cannot read {path}: {exc}") from exc
    missing = set(required) - set(df.columns)
    if missing:
        raise RunDirError(f"corrupt {kind} file {path}: missing columns {sorted(missing)}")
    return df


def _read_landscape_table(path: Path) -> pd.DataFrame:
    df = _read_parquet(path, LANDSCAPE_COLUMNS, "landscape")
    return df[list(LANDSCAPE_COLUMNS)].astype(LANDSCAPE_COLUMNS)


__all__ = ["RunDir", "RunDirError", "RunDirWriteError", "RunLockedError", "LockTakenOverError", "RunLock",
           "lock_run_dirs", "lock_dir", "lock_table", "table_lock_file", "write_table", "read_table", "evaluate_table_path", "EVALUATE_TABLE_PATTERN",
           "TableReadError", "Champion", "RunState", "FORMAT_VERSION", "HISTORY_COLUMNS",
           "DIVERSITY_COLUMNS", "ALL_HISTORY_COLUMNS", "history_frame", "config_differences"]
__all__ += ["LandscapeDir", "LANDSCAPE_COLUMNS"]
