"""Controller specifications and the PyTorch reference for the research MLPs.

The in-kernel forward pass reads one flat parameter row per robot. Its layout is fixed here
as ``torch.nn.utils.parameters_to_vector`` order of ``Sequential(Linear, ReLU, Linear)``:
W1 (hidden, n_in) row-major, b1, W2 (n_out, hidden) row-major, b2. The helpers below let tests
compare the kernels with real torch modules and with a batched torch forward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .constants import (CONTROLLER_NAMES, MAX_MULTIPLIER, MIN_MULTIPLIER, N_FEATURES, N_HIDDEN,
                        OFFSET_SHIFT)


def _mlp_params(n_in: int, n_hidden: int, n_out: int) -> int:
    return n_in * n_hidden + n_hidden + n_hidden * n_out + n_out


@dataclass(frozen=True)
class ControllerSpec:
    """Sizes of one controller kind; ``n_params`` is the length of a flat weight row."""

    name: str
    grid_shape: tuple[int, int] | None
    n_inputs: int
    n_hidden: int
    n_outputs: int
    n_params: int

    @property
    def learnable(self) -> bool:
        return self.n_params > 0

    def _require_network(self) -> None:
        if not self.learnable:
            raise ValueError(f"controller {self.name!r} has no network")

    def reference_module(self, dtype: torch.dtype = torch.float64) -> torch.nn.Sequential:
        """The network as real torch layers (its parameter order defines the flat layout)."""
        self._require_network()
        return torch.nn.Sequential(
            torch.nn.Linear(self.n_inputs, self.n_hidden),
            torch.nn.ReLU(),
            torch.nn.Linear(self.n_hidden, self.n_outputs),
        ).to(dtype)

    def init_weights(
        self,
        n: int,
        generator: torch.Generator,
        dtype: torch.dtype = torch.float64,
        device: str | torch.device = "cpu",
    ) -> torch.Tensor:
        """(n, P) rows distributed as nn.Linear's default init, drawn only from ``generator``.

        nn.Linear uses kaiming_uniform(a=sqrt(5)) for weights, i.e. U(-1/sqrt(fan_in),
        1/sqrt(fan_in)), and the same bound for biases. Draws happen on the CPU so results do
        not depend on ``device``.
        """
        self._require_network()
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        h, i, o = self.n_hidden, self.n_inputs, self.n_outputs
        parts = []
        for size, fan_in in ((h * i, i), (h, i), (o * h, h), (o, h)):
            bound = 1.0 / math.sqrt(fan_in)
            parts.append(torch.empty(n, size, dtype=dtype).uniform_(-bound, bound, generator=generator))
        return torch.cat(parts, dim=1).to(device)

    def load_row(self, module: torch.nn.Module, row: torch.Tensor) -> torch.nn.Module:
        """Copy one flat row into ``module`` (in place, via vector_to_parameters)."""
        self._require_network()
        if row.shape != (self.n_params,):
            raise ValueError(f"row must have shape ({self.n_params},), got {tuple(row.shape)}")
        first = next(module.parameters())
        torch.nn.utils.vector_to_parameters(row.to(first.dtype), module.parameters())
        return module

    def forward(self, weights: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Batched raw outputs (N, M, n_out) for weights (N, P) and obs (N, M, n_in)."""
        self._require_network()
        return mlp_forward(weights, obs, self.n_hidden, self.n_outputs)

    def offsets(self, weights: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Batched research offsets sigmoid(out) - 0.4, in (-0.4, 0.6)."""
        return output_offset(self.forward(weights, obs))

    def reference_offsets(self, weights: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Offsets through real nn.Sequential modules, one robot at a time (a test oracle)."""
        self._require_network()
        weights, obs = _check_batch(weights, obs, self.n_params, self.n_inputs)
        module = self.reference_module(weights.dtype).to(weights.device)
        out = []
        with torch.no_grad():
            for row, o in zip(weights, obs):
                out.append(output_offset(self.load_row(module, row)(o.to(weights.dtype))))
        return torch.stack(out) if out else obs.new_zeros(0, obs.shape[1], self.n_outputs)


def _check_batch(weights: torch.Tensor, obs: torch.Tensor, n_params: int, n_in: int):
    if weights.ndim != 2 or weights.shape[1] != n_params:
        raise ValueError(f"weights must have shape (N, {n_params}), got {tuple(weights.shape)}")
    if obs.ndim != 3 or obs.shape[0] != weights.shape[0] or obs.shape[2] != n_in:
        raise ValueError(f"obs must have shape ({weights.shape[0]}, M, {n_in}), got {tuple(obs.shape)}")
    return weights, obs


def mlp_forward(
    weights: torch.Tensor, obs: torch.Tensor, n_hidden: int = N_HIDDEN, n_outputs: int | None = None
) -> torch.Tensor:
    """Batched forward of flat rows: weights (N, P), obs (N, M, n_in) -> raw outputs (N, M, n_out).

    The rows are unpacked with views, so all N networks run as batched matmuls. ``n_outputs``
    is inferred from P when not given.
    """
    n, n_in = weights.shape[0], obs.shape[-1]
    h = n_hidden
    if n_outputs is None:
        n_outputs, rem = divmod(weights.shape[1] - h * n_in - h, h + 1)
        if rem or n_outputs < 1:
            raise ValueError(f"cannot infer n_outputs from P={weights.shape[1]}, n_in={n_in}, hidden={h}")
    _check_batch(weights, obs, _mlp_params(n_in, h, n_outputs), n_in)
    o = n_outputs
    s1, s2, s3 = h * n_in, h * n_in + h, h * n_in + h + o * h
    w1 = weights[:, :s1].view(n, h, n_in)
    b1 = weights[:, s1:s2]
    w2 = weights[:, s2:s3].view(n, o, h)
    b2 = weights[:, s3:]
    x = obs.to(weights.dtype)
    hidden = torch.relu(torch.baddbmm(b1.unsqueeze(1), x, w1.transpose(1, 2)))
    return torch.baddbmm(b2.unsqueeze(1), hidden, w2.transpose(1, 2))


def output_offset(out: torch.Tensor) -> torch.Tensor:
    """Research NN head: sigmoid(out) - 0.4 (an action offset; multiplier = 1 + offset)."""
    return torch.sigmoid(out) - OFFSET_SHIFT


def fixed_offset(time_signal: float) -> float:
    """The fixed controller's offset for every actuator: -0.4 (contract) or 0.6 (expand)."""
    return time_signal - OFFSET_SHIFT


def offset_to_multiplier(offset):
    """Target length multiplier clip(1 + offset, 0.6, 1.6) (EvoGym 1.0.0 semantics)."""
    if isinstance(offset, torch.Tensor):
        return torch.clamp(1.0 + offset, MIN_MULTIPLIER, MAX_MULTIPLIER)
    return min(max(1.0 + offset, MIN_MULTIPLIER), MAX_MULTIPLIER)


def time_signal(decision: int) -> float:
    """sin(pi*((k mod 2)/2)) at decision k: exactly 0.0, 1.0, 0.0, ... starting at reset."""
    return float(decision % 2)


def _check_shape(grid_shape) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in grid_shape)
    except (TypeError, ValueError):
        raise ValueError(f"grid_shape must be a pair (H, W), got {grid_shape!r}") from None
    if h < 1 or w < 1 or (h, w) != tuple(grid_shape):
        raise ValueError(f"grid_shape must be two positive integers, got {grid_shape!r}")
    return h, w


def get_controller(name: str, grid_shape: tuple[int, int] | None = None) -> ControllerSpec:
    """Spec for 'fixed', 'modular' or 'global'.

    Only 'global' depends on (and keeps) ``grid_shape``; the others validate and ignore it,
    so specs compare equal across body sizes.
    """
    if name not in CONTROLLER_NAMES:
        raise ValueError(f"unknown controller {name!r}: expected one of {', '.join(CONTROLLER_NAMES)}")
    shape = None if grid_shape is None else _check_shape(grid_shape)
    if name == "fixed":
        return ControllerSpec("fixed", None, 0, 0, 0, 0)
    if name == "modular":
        n_in = 9 * N_FEATURES + 1
        return ControllerSpec("modular", None, n_in, N_HIDDEN, 1, _mlp_params(n_in, N_HIDDEN, 1))
    if shape is None:
        raise ValueError("the global controller needs grid_shape=(H, W)")
    cells = shape[0] * shape[1]
    n_in = N_FEATURES * cells + 1
    return ControllerSpec("global", shape, n_in, N_HIDDEN, cells, _mlp_params(n_in, N_HIDDEN, cells))
