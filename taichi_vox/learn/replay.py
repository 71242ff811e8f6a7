"""Trained PPO policies played again, for pictures: the actions their deterministic policy takes.

A PPO controller is a network over the gymnasium observation, which `evaluate`'s in-kernel
controllers do not compute; so a replay steps the task's `VoxelVectorEnv` with the mean action
(as the training's evaluation does, from reset seed `ppo.EVAL_SEED`) and keeps each env step's
action. The analysis re-simulates those actions open loop (`evaluation.record_trajectories` with
an action array) to draw the episode, the same physics step for step.

Two sources: the champion of a `tvox evolve --controller ppo` run (its policy row in champion.pt,
`codesign.PolicyLayout`) and a `tvox ppo` directory (policy.pt's best weights, one per body).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch


@dataclass
class PolicyEpisodes:
    """One deterministic episode per body: `actions` (B, T, A) target multipliers per env step
    (rows past a body's own `lengths[b]` repeat its last action), `returns` (B,) the episode
    return as the training's evaluation sums it (EvoGym's eval_policy: the ending step's reward
    not counted), so a champion's replay returns its stored fitness."""

    task_id: str
    bodies: list[np.ndarray]
    actions: np.ndarray
    lengths: np.ndarray
    returns: np.ndarray


def _masks(env) -> tuple[torch.Tensor, torch.Tensor]:
    """The padding masks of every environment (observation, action), as the training built them."""
    _, info = env.reset(seed=0)
    return torch.as_tensor(info["observation_mask"]), torch.as_tensor(info["action_mask"])


@torch.no_grad()
def play_policy(env, policy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step every environment of `env` (one per body of `policy`) with the policy's mean action
    until each episode ended; returns (actions (B, T, A), lengths (B,), returns (B,))."""
    from .ppo import EVAL_SEED

    dtype = next(policy.parameters()).dtype
    low = torch.as_tensor(env.single_action_space.low, dtype=dtype)
    high = torch.as_tensor(env.single_action_space.high, dtype=dtype)
    obs, _ = env.reset(seed=EVAL_SEED)
    B = env.num_envs
    done = np.zeros(B, dtype=bool)
    lengths = np.zeros(B, dtype=np.int64)
    total = np.zeros(B)
    actions = []
    while not done.all():
        mean, _ = policy(torch.as_tensor(np.asarray(obs), dtype=dtype).view(B, 1, -1))
        applied = torch.maximum(torch.minimum(mean.reshape(B, -1), high), low).numpy().astype(np.float64)
        actions.append(applied)
        obs, reward, terminated, truncated, _ = env.step(applied)
        ended = (np.asarray(terminated) | np.asarray(truncated)) & ~done
        lengths[ended] = len(actions)
        done |= ended
        total += np.where(done, 0.0, np.asarray(reward))  # as the training's evaluation: not the ending step
    acts = np.stack(actions, axis=1)  # (B, T, A)
    for b in range(B):  # after its end a body holds its last action (the frames stop there anyway)
        acts[b, lengths[b]:] = acts[b, lengths[b] - 1]
    return acts, lengths, total


def _episodes(task_id, bodies, make_policy, *, max_steps: int, arch: str, precision: str,
              connections=None) -> PolicyEpisodes:
    from ..gym.vector import VoxelVectorEnv

    env = VoxelVectorEnv(task_id, len(bodies), bodies=list(bodies), connections=connections, arch=arch,
                         precision=precision, max_episode_steps=max_steps)
    try:
        policy = make_policy(*_masks(env))
        actions, lengths, returns = play_policy(env, policy)
    finally:
        env.close()
    return PolicyEpisodes(task_id, [np.asarray(b) for b in bodies], actions, lengths, returns)


def champion_episodes(config: dict, body, row, *, arch: str = "cpu", steps: int | None = None) -> PolicyEpisodes:
    """The episode of a `--controller ppo` run's champion: `config` its config.json, `row` the
    champion's policy row (champion.pt); `steps` the episode limit (default: the run's)."""
    from .codesign import PolicyLayout
    from .config import PPOConfig
    from .policy import StackedActorCritic

    settings = PPOConfig.from_dict(config["ppo"])
    shape = config["ppo_policy_row"]
    layout = PolicyLayout(int(shape["obs_width"]), int(shape["act_width"]), tuple(settings.hidden))

    def make(obs_mask, act_mask):
        policy = StackedActorCritic(obs_mask, act_mask, settings.hidden, settings.log_std_init,
                                    getattr(torch, settings.dtype))
        layout.load(policy, torch.as_tensor(row).reshape(1, -1))
        return policy

    return _episodes(config["env"], [np.asarray(body)], make, max_steps=int(steps or config.get("steps") or settings.max_episode_steps),
                     arch=arch, precision=settings.precision)


def is_ppo_dir(path) -> bool:
    """Whether `path` is a `tvox ppo` output directory (its config.json names a task and PPO settings)."""
    import json

    f = Path(path) / "config.json"
    try:
        cfg = json.loads(f.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(cfg, dict) and "task_id" in cfg and "ppo" in cfg and "env" not in cfg


def ppo_dir_episodes(path, *, arch: str = "cpu") -> PolicyEpisodes:
    """The episodes of a finished `tvox ppo` directory's bodies under their best-evaluated
    weights; ValueError (naming the directory) before training finished (no policy.pt)."""
    import json

    from .config import PPOConfig
    from .policy import StackedActorCritic

    path = Path(path)
    cfg = json.loads((path / "config.json").read_text())
    if not (path / "policy.pt").exists():
        raise ValueError(f"{path}: the tvox ppo run has not finished (no policy.pt yet; rerun its command)")
    saved = torch.load(path / "policy.pt", map_location="cpu", weights_only=False)
    settings = PPOConfig.from_dict(cfg["ppo"])
    bodies = [np.asarray(b["structure"], dtype=np.int64) for b in cfg["bodies"]]
    connections = [None if b.get("connections") is None else np.asarray(b["connections"]) for b in cfg["bodies"]]

    def make(obs_mask, act_mask):
        policy = StackedActorCritic(saved["obs_mask"], saved["act_mask"], settings.hidden, settings.log_std_init,
                                    getattr(torch, settings.dtype))
        policy.load_state_dict(saved["best"])
        return policy

    return _episodes(cfg["task_id"], bodies, make, max_steps=settings.max_episode_steps, arch=arch,
                     precision=settings.precision, connections=connections)


def ppo_dir_names(path) -> list[str]:
    """The body names of a `tvox ppo` directory, in training order."""
    import json

    return [b["name"] for b in json.loads((Path(path) / "config.json").read_text())["bodies"]]


__all__ = ["PolicyEpisodes", "play_policy", "champion_episodes", "ppo_dir_episodes", "is_ppo_dir", "ppo_dir_names"]
