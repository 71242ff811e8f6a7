"""PPO's optimisation phase: epochs of per-body minibatches, one Adam step each."""
from __future__ import annotations

import torch

from .config import PPOConfig
from .losses import Minibatch, clip_grad_norm_per_body, ppo_losses
from .policy import StackedActorCritic

TERMS = ("policy", "value", "entropy", "clip_fraction", "approx_kl")


def ppo_update(policy: StackedActorCritic, optimizer: torch.optim.Optimizer, data: dict, config: PPOConfig,
               generators: list[torch.Generator], orders: list[torch.Tensor] | None = None) -> dict:
    """`n_epochs` passes over `data` ({Minibatch field: (B, N, ...)}), each in a fresh per-body
    order (`torch.randperm` from body b's generator, or `orders[epoch]` (B, N) when given), cut
    into minibatches of `batch_size` (the last one shorter, as SB3); per minibatch the summed
    per-body losses are backpropagated, each body's gradient clipped on its own norm and Adam
    stepped. Returns the per-body means of the loss terms over all minibatches, numpy (B,)."""
    B, N = data["obs"].shape[:2]
    device = data["obs"].device
    rows = torch.arange(B, device=device)[:, None]
    params = list(policy.parameters())
    sums = {k: torch.zeros(B, dtype=torch.float64) for k in TERMS}
    count = 0
    for epoch in range(config.n_epochs):
        if orders is not None:
            order = orders[epoch].to(device)
        else:
            order = torch.stack([torch.randperm(N, generator=g) for g in generators]).to(device)
        for start in range(0, N, config.batch_size):
            idx = order[:, start:start + config.batch_size]
            mb = Minibatch(**{k: v[rows, idx] for k, v in data.items()})
            terms = ppo_losses(policy, mb, config.clip_range, config.ent_coef, config.vf_coef,
                               config.normalize_advantage)
            optimizer.zero_grad()
            terms.loss.sum().backward()
            clip_grad_norm_per_body(params, config.max_grad_norm)
            optimizer.step()
            for k in TERMS:
                sums[k] += getattr(terms, k).detach().double().cpu()
            count += 1
    return {k: (v / max(count, 1)).numpy() for k, v in sums.items()}
