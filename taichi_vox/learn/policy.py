"""One Gaussian policy and one value network per body, stacked over bodies.

Every weight is a (bodies, in, out) tensor and every layer one batched matmul
(`torch.baddbmm`), so B bodies cost about as much as one large network. Body b's slice is
exactly stable-baselines3's `MlpPolicy` for that body alone: separate policy and value MLPs
(tanh, `hidden` units), a linear mean head, a state-independent log std, a linear value head.

Bodies of different sizes share the padded widths of `VoxelVectorEnv`: body b's real
observation entries are `obs_mask[b]` and its real actuators `act_mask[b]`. Padded inputs are
0, so their weight rows never act and never get a gradient; padded actions are dropped from
the log-probability and entropy, so their mean and log std never get a gradient either.
"""
from __future__ import annotations

import math

import torch
from torch import nn

LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def _orthogonal(rows: int, cols: int, gain: float, generator: torch.Generator, dtype) -> torch.Tensor:
    """A (rows, cols) orthogonal matrix times `gain` (torch's orthogonal_ init, drawn from `generator`)."""
    w = torch.empty(rows, cols, dtype=torch.float64)
    nn.init.orthogonal_(w, gain=gain, generator=generator)
    return w.to(dtype)


class StackedActorCritic(nn.Module):
    """Policy and value MLPs for `n_bodies` bodies.

    Shapes: obs (B, M, D) -> mean (B, M, A), value (B, M); log_std (B, A).
    """

    def __init__(self, obs_mask: torch.Tensor, act_mask: torch.Tensor, hidden=(64, 64), log_std_init: float = 0.0,
                 dtype=torch.float32):
        super().__init__()
        obs_mask, act_mask = torch.as_tensor(obs_mask, dtype=torch.bool), torch.as_tensor(act_mask, dtype=torch.bool)
        B, D = obs_mask.shape
        A = act_mask.shape[1]
        self.register_buffer("obs_mask", obs_mask.clone())
        self.register_buffer("act_mask", act_mask.clone())
        self.hidden = tuple(hidden)
        widths = (D, *self.hidden)
        self.pi_w = nn.ParameterList([nn.Parameter(torch.zeros(B, i, o, dtype=dtype)) for i, o in zip(widths, widths[1:])])
        self.pi_b = nn.ParameterList([nn.Parameter(torch.zeros(B, 1, o, dtype=dtype)) for o in widths[1:]])
        self.vf_w = nn.ParameterList([nn.Parameter(torch.zeros(B, i, o, dtype=dtype)) for i, o in zip(widths, widths[1:])])
        self.vf_b = nn.ParameterList([nn.Parameter(torch.zeros(B, 1, o, dtype=dtype)) for o in widths[1:]])
        self.mean_w = nn.Parameter(torch.zeros(B, widths[-1], A, dtype=dtype))
        self.mean_b = nn.Parameter(torch.zeros(B, 1, A, dtype=dtype))
        self.value_w = nn.Parameter(torch.zeros(B, widths[-1], 1, dtype=dtype))
        self.value_b = nn.Parameter(torch.zeros(B, 1, 1, dtype=dtype))
        self.log_std = nn.Parameter(torch.where(act_mask, log_std_init, 0.0).to(dtype))
        self._actuators = [torch.nonzero(m).flatten() for m in act_mask]

    @property
    def n_bodies(self) -> int:
        return self.obs_mask.shape[0]

    # --- initialisation ---------------------------------------------------------------------
    @torch.no_grad()
    def initialise(self, generators: list[torch.Generator], action_centre: torch.Tensor | None = None) -> None:
        """SB3's orthogonal initialisation, body by body on its real widths: hidden layers gain
        sqrt(2), mean head 0.01, value head 1, biases 0; body b draws from `generators[b]`
        (policy layers, then value layers, then the heads). With `action_centre` (A,), the mean
        head's bias starts there on every real actuator instead of 0."""
        for b, gen in enumerate(generators):
            rows = torch.nonzero(self.obs_mask[b]).flatten()
            acts = torch.nonzero(self.act_mask[b]).flatten()
            for ws in (self.pi_w, self.vf_w):
                for k, w in enumerate(ws):
                    fan_in = len(rows) if k == 0 else w.shape[1]
                    block = _orthogonal(w.shape[2], fan_in, math.sqrt(2), gen, w.dtype).T
                    w[b].zero_()
                    if k == 0:
                        w[b, rows] = block
                    else:
                        w[b] = block
            self.mean_w[b].zero_()
            self.mean_w[b][:, acts] = _orthogonal(len(acts), self.mean_w.shape[1], 0.01, gen, self.mean_w.dtype).T
            self.value_w[b] = _orthogonal(1, self.value_w.shape[1], 1.0, gen, self.value_w.dtype).T
        for p in (*self.pi_b, *self.vf_b, self.mean_b, self.value_b):
            p.zero_()
        if action_centre is not None:
            self.mean_b.copy_(torch.where(self.act_mask[:, None, :], action_centre.to(self.mean_b.dtype), 0.0))

    # --- forward ----------------------------------------------------------------------------
    @staticmethod
    def _mlp(x: torch.Tensor, weights, biases) -> torch.Tensor:
        for w, b in zip(weights, biases):
            x = torch.tanh(torch.baddbmm(b, x, w))
        return x

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Action means (B, M, A) and values (B, M) for observations (B, M, D)."""
        mean = torch.baddbmm(self.mean_b, self._mlp(obs, self.pi_w, self.pi_b), self.mean_w)
        value = torch.baddbmm(self.value_b, self._mlp(obs, self.vf_w, self.vf_b), self.value_w)[..., 0]
        return mean, value

    def log_prob(self, mean: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Diagonal-Gaussian log-density of `actions` (B, M, A) over each body's real actuators."""
        log_std = self.log_std[:, None, :]
        z = (actions - mean) * torch.exp(-log_std)
        per_dim = -0.5 * z * z - log_std - LOG_SQRT_2PI
        return (per_dim * self.act_mask[:, None, :]).sum(-1)

    def entropy(self) -> torch.Tensor:
        """Per-body entropy (B,) of the Gaussian (the same for every sample: the std is state-free)."""
        return ((0.5 + LOG_SQRT_2PI + self.log_std) * self.act_mask).sum(-1)

    def sample(self, mean: torch.Tensor, generators: list[torch.Generator]) -> torch.Tensor:
        """Actions (B, M, A) drawn around `mean`, body b's noise from `generators[b]` (so a body's
        draws do not depend on which other bodies share the batch)."""
        B, M, A = mean.shape
        noise = torch.zeros(B, M, A, dtype=torch.float64)
        for b, g in enumerate(generators):  # only the real actuators draw: padding does not shift a stream
            acts = self._actuators[b]
            noise[b][:, acts] = torch.randn(M, len(acts), generator=g, dtype=torch.float64)
        return mean + torch.exp(self.log_std)[:, None, :] * noise.to(device=mean.device, dtype=mean.dtype)
