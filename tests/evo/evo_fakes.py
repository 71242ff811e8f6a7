"""Cheap stand-ins for the simulator and the controller spec (no Taichi compile).

A module of its own (not conftest) so that tests can import them by name: `from conftest
import ...` would find whichever folder's conftest came first in a whole-suite run."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class FakeResult:
    fitness: np.ndarray


class FakeEvaluate:
    """fitness = #actuators + 0.1 #filled + 0.3 tanh(sum of weights): a pure function of one
    individual, so it does not depend on the batch it is evaluated in."""

    def __init__(self):
        self.calls = []  # (n bodies, kwargs)

    def __call__(self, bodies, **kwargs):
        self.calls.append((len(bodies), kwargs))
        w = kwargs.get("weights")
        out = np.empty(len(bodies))
        for k, b in enumerate(bodies):
            b = np.asarray(b)
            f = np.isin(b, (3, 4)).sum() + 0.1 * (b != 0).sum()
            if w is not None and w.shape[1] > 0:
                f += 0.3 * float(torch.tanh(w[k].sum()))
            out[k] = f
        return FakeResult(out)


class FakeSpec:
    """Controller spec with a handful of parameters."""

    def __init__(self, n_params: int = 6):
        self.n_params = n_params

    def init_weights(self, n, generator=None, dtype=torch.float64):
        return 0.5 * torch.randn((n, self.n_params), generator=generator, dtype=dtype)


class FixedSpec:
    n_params = 0

    def init_weights(self, n, generator=None, dtype=torch.float64):
        return torch.zeros((n, 0), dtype=dtype)
