"""A rollout of every body's environments, and its advantages by GAE.

Tensors are (T, B, E, ...): step, body, environment of that body. `VoxelVectorEnv` resets an
environment on the step after its episode ended (gymnasium's next-step autoreset): that step's
action is ignored and its reward is 0, so the sample is kept out of the loss (`valid` False).
A truncated episode's last reward is bootstrapped with the value of its final observation, as
stable-baselines3 does (``reward += gamma * V(final obs)``); here that observation is the one the
truncating step returned, so its value is the next sample's (or the rollout's last) value.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class Rollout:
    obs: torch.Tensor  # (T, B, E, D)
    actions: torch.Tensor  # (T, B, E, A) as sampled (before clipping to the action limits)
    log_probs: torch.Tensor  # (T, B, E)
    values: torch.Tensor  # (T, B, E)
    rewards: torch.Tensor  # (T, B, E)
    dones: torch.Tensor  # (T, B, E) bool: the episode ended at this step (terminated or truncated)
    truncated: torch.Tensor  # (T, B, E) bool
    valid: torch.Tensor  # (T, B, E) bool: a real transition (not an autoreset step)

    @classmethod
    def empty(cls, T: int, B: int, E: int, D: int, A: int, dtype, device) -> "Rollout":
        z = lambda *s, dt=dtype: torch.zeros(*s, dtype=dt, device=device)  # noqa: E731
        return cls(z(T, B, E, D), z(T, B, E, A), z(T, B, E), z(T, B, E), z(T, B, E), z(T, B, E, dt=torch.bool),
                   z(T, B, E, dt=torch.bool), z(T, B, E, dt=torch.bool))


def bootstrap_truncated(rewards, values, truncated, last_values, gamma: float) -> torch.Tensor:
    """Rewards with gamma * V(final observation) added where an episode was truncated."""
    next_values = torch.cat([values[1:], last_values[None]], 0)
    return rewards + gamma * next_values * truncated


def gae(rewards, values, dones, last_values, gamma: float, gae_lambda: float):
    """Generalised advantage estimation (Schulman et al. 2016, eq. 16) over (T, ...) tensors.

    `dones[t]`: the episode ended at step t, so step t+1 starts a new one (no bootstrap across
    it); `last_values`: the value of the observation after the last step. Returns
    (advantages, returns = advantages + values).
    """
    T = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(last_values)
    for t in reversed(range(T)):
        next_values = last_values if t == T - 1 else values[t + 1]
        not_done = 1.0 - dones[t].to(rewards.dtype)
        delta = rewards[t] + gamma * next_values * not_done - values[t]
        running = delta + gamma * gae_lambda * not_done * running
        advantages[t] = running
    return advantages, advantages + values
