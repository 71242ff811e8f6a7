"""PPO's loss terms per body and gradient clipping per body (stable-baselines3's math).

Every quantity is a per-body mean over that body's valid samples of the minibatch, so the
summed loss gives each body exactly the gradient its own loss would: bodies never mix.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from .policy import StackedActorCritic


@dataclass
class Minibatch:
    obs: torch.Tensor  # (B, m, D)
    actions: torch.Tensor  # (B, m, A)
    old_log_probs: torch.Tensor  # (B, m)
    advantages: torch.Tensor  # (B, m)
    returns: torch.Tensor  # (B, m)
    valid: torch.Tensor  # (B, m) bool


@dataclass
class LossTerms:
    """Per-body (B,) tensors; `loss` = policy + ent_coef * entropy + vf_coef * value."""
    loss: torch.Tensor
    policy: torch.Tensor
    value: torch.Tensor
    entropy: torch.Tensor
    clip_fraction: torch.Tensor
    approx_kl: torch.Tensor


def _mean(x: torch.Tensor, w: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    return (x * w).sum(-1) / n


def normalise_advantages(adv: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(adv - mean) / (std + 1e-8) per body over its valid samples, with the unbiased std as
    SB3 (torch's default); left as they are where a body has fewer than two."""
    w = valid.to(adv.dtype)
    n = w.sum(-1, keepdim=True)
    mean = (adv * w).sum(-1, keepdim=True) / n.clamp(min=1)
    var = (((adv - mean) * w) ** 2).sum(-1, keepdim=True) / (n - 1).clamp(min=1)
    return torch.where(n > 1, (adv - mean) / (var.sqrt() + 1e-8), adv)


def ppo_losses(policy: StackedActorCritic, mb: Minibatch, clip_range: float, ent_coef: float, vf_coef: float,
               normalize_advantage: bool = True) -> LossTerms:
    """Schulman et al. 2017: L = -E[min(r A, clip(r, 1-eps, 1+eps) A)] - c_ent H + c_vf E[(V - R)^2]."""
    mean, values = policy(mb.obs)
    log_prob = policy.log_prob(mean, mb.actions)
    w = mb.valid.to(mean.dtype)
    n = w.sum(-1).clamp(min=1)
    adv = normalise_advantages(mb.advantages, mb.valid) if normalize_advantage else mb.advantages
    log_ratio = log_prob - mb.old_log_probs
    ratio = torch.exp(log_ratio)
    surrogate = torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip_range, 1 + clip_range))
    policy_loss = -_mean(surrogate, w, n)
    value_loss = _mean((mb.returns - values) ** 2, w, n)
    entropy_loss = -policy.entropy() * (w.sum(-1) > 0)
    loss = policy_loss + ent_coef * entropy_loss + vf_coef * value_loss
    with torch.no_grad():
        clip_fraction = _mean(((ratio - 1).abs() > clip_range).to(mean.dtype), w, n)
        approx_kl = _mean(torch.exp(log_ratio) - 1 - log_ratio, w, n)
    return LossTerms(loss, policy_loss, value_loss, entropy_loss, clip_fraction, approx_kl)


@torch.no_grad()
def clip_grad_norm_per_body(parameters, max_norm: float) -> torch.Tensor:
    """Scale each body's gradient (the b-th slice of every parameter) to L2 norm <= max_norm,
    as torch.nn.utils.clip_grad_norm_ does for one network; returns the norms before (B,)."""
    grads = [p.grad for p in parameters if p.grad is not None]
    B = grads[0].shape[0]
    norm = torch.stack([g.reshape(B, -1).pow(2).sum(1) for g in grads]).sum(0).sqrt()
    coef = (max_norm / (norm + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(B, *([1] * (g.dim() - 1))))
    return norm
