"""What the episode kernel needs to know about the controller of one batch (`ControllerPlan`)."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from .layout import CONTROLLER, CONTROLLER_KIND


@dataclass
class ControllerPlan:
    """What the kernel needs to know about the controller of one batch."""

    kind: int  # layout.CONTROLLER
    actions: np.ndarray  # open-loop multipliers (N, steps, A), or a dummy
    weights: torch.Tensor | np.ndarray  # (N, P), or a dummy
    n_inputs: int = 0
    grid: tuple[int, int] = (1, 1)  # the global controller's grid
    record: bool = False

    @classmethod
    def fixed(cls, record: bool = False) -> "ControllerPlan":
        """The fixed controller (no weights)."""
        return cls(CONTROLLER.fixed, np.zeros((1, 1, 1)), np.zeros((1, 1)), record=record)

    @classmethod
    def network(cls, name: str, weights, n_inputs: int, grid: tuple[int, int], record: bool = False) -> "ControllerPlan":
        """A network controller by name ('modular', 'global') with per-robot weights (N, P)."""
        if name not in CONTROLLER_KIND or CONTROLLER_KIND[name] == CONTROLLER.fixed:
            raise ValueError(f"unknown network controller {name!r}")
        return cls(CONTROLLER_KIND[name], np.zeros((1, 1, 1)), weights, int(n_inputs), tuple(grid), record)

    @classmethod
    def open_loop(cls, actions: np.ndarray) -> "ControllerPlan":
        """Target length multipliers (N, steps, A) given for every env step."""
        return cls(CONTROLLER.open_loop, actions, np.zeros((1, 1)))

    def subset(self, idx: np.ndarray) -> "ControllerPlan":
        """The plan of the robots `idx` of the batch."""
        actions = self.actions if self.kind != CONTROLLER.open_loop else self.actions[idx]
        weights = self.weights
        if self.kind in (CONTROLLER.modular, CONTROLLER.global_):
            weights = weights[torch.as_tensor(idx)] if isinstance(weights, torch.Tensor) else weights[idx]
        return replace(self, actions=np.ascontiguousarray(actions), weights=weights)


FIXED_PLAN = ControllerPlan(CONTROLLER.fixed, np.zeros((1, 1, 1)), np.zeros((1, 1)))

__all__ = ["ControllerPlan", "FIXED_PLAN"]
