"""PPO output directories: `PPODir` is the only code that reads or writes their files.

Layout::

    config.json        task, bodies (+ connections), seed, PPO settings, taichi_vox version
    summary.json       eval_return per body (best evaluation, as EvoGym's run_ppo returns),
                       final_eval_return, env_steps_per_s, num_envs, timesteps, wall times
    history.parquet    the learning curve: one row per body per update (see `HISTORY_COLUMNS`)
    policy.pt          {"final": state_dict, "best": state_dict (each body's best-evaluated
                       weights), "config", "obs_mask", "act_mask"}
    checkpoint.pt      everything `PPOTrainer.load_state_dict` needs to go on bit for bit
    writer.lock        only while a process trains the run: its host and PID

Files are written as evolve's run directories are (`taichi_vox.durable`): to a temporary name,
fsync'ed and renamed into place, so a crash leaves the last complete checkpoint, and a failed
write (full disk, read-only directory) is one line, `RunDirWriteError`, after which the same
command resumes. One writer at a time: `lock` refuses a second one naming the holder, and a
writer whose lock was taken over is refused its next write (`LockTakenOverError`). A directory
holding a run with a different configuration is refused.
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import pandas as pd
import torch

from ..durable import RunLock, atomic_write, make_dirs

HISTORY_COLUMNS = {
    "body": "int64", "update": "int64", "timesteps": "int64", "wall_time": "float64",
    "episodes": "int64", "episode_return": "float64", "policy_loss": "float64", "value_loss": "float64",
    "entropy_loss": "float64", "approx_kl": "float64", "clip_fraction": "float64", "std": "float64",
    "eval_return": "float64",
}


class PPODirError(ValueError):
    """A PPO output directory that cannot be used (named in the message)."""


def _torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


class PPODir:
    LOCK = "writer.lock"

    def __init__(self, path):
        self.path = Path(path)

    def lock(self) -> RunLock:
        """This directory's writer lock (a context manager; RunLockedError naming the holder)."""
        return RunLock(self.path / self.LOCK, what="PPO run")

    def _write(self, name: str, data: bytes) -> None:
        atomic_write(self.path / name, data, lock_file=self.path / self.LOCK)

    @property
    def checkpoint_path(self) -> Path:
        return self.path / "checkpoint.pt"

    def prepare(self, config: dict) -> bool:
        """Create the directory for `config`; True when it holds a checkpoint of that same run
        (to resume). A directory with another run's config.json is refused."""
        existing = self.path / "config.json"
        if existing.exists():
            try:
                old = json.loads(existing.read_text())
            except (OSError, ValueError) as exc:
                raise PPODirError(f"{existing}: unreadable ({exc})") from None
            # (where the --env-module file lives may change; the task's definition may not)
            strip = lambda d: {k: v for k, v in d.items() if k not in ("version", "env_module")}  # noqa: E731
            if strip(old) != strip(config):
                changed = sorted(k for k in set(old) | set(config)
                                 if old.get(k) != config.get(k) and k not in ("version", "env_module"))
                raise PPODirError(f"{self.path} holds another PPO run (differs in {', '.join(changed)}); "
                                  "choose another --out")
            return self.checkpoint_path.exists()
        make_dirs(self.path)
        self._write("config.json", (json.dumps(config, indent=2, sort_keys=True) + "\n").encode())
        return False

    def save_checkpoint(self, state: dict) -> None:
        self._write(self.checkpoint_path.name, _torch_bytes(state))

    def load_checkpoint(self) -> dict:
        try:
            return torch.load(self.checkpoint_path, map_location="cpu", weights_only=False)
        except Exception as exc:  # noqa: BLE001 - any unreadable checkpoint is one error
            raise PPODirError(f"{self.checkpoint_path}: unreadable checkpoint ({exc})") from None

    def write_results(self, summary: dict, history: pd.DataFrame, policy: dict) -> None:
        history = history.reindex(columns=list(HISTORY_COLUMNS)).astype(HISTORY_COLUMNS)
        buf = io.BytesIO()
        history.to_parquet(buf, index=False)
        self._write("history.parquet", buf.getvalue())
        self._write("policy.pt", _torch_bytes(policy))
        self._write("summary.json", (json.dumps(summary, indent=2, sort_keys=True) + "\n").encode())

    def read_summary(self) -> dict:
        return json.loads((self.path / "summary.json").read_text())

    def read_history(self) -> pd.DataFrame:
        return pd.read_parquet(self.path / "history.parquet")
