"""Controllers of the co-optimisation experiments: specs, torch reference, observations.

Names and sizes (`constants`) import nothing; the specs and observation builders import torch
and numpy, so they load on first use (`tvox --help` must not pay for torch: about 1.6 s).
"""
from importlib import import_module

from .constants import (CONTROLLER_NAMES, LEARNABLE_CONTROLLERS, MAX_MULTIPLIER, MIN_MULTIPLIER,
                        N_FEATURES, N_HIDDEN)

_LAZY = {
    "ControllerSpec": "spec", "get_controller": "spec", "mlp_forward": "spec", "output_offset": "spec",
    "fixed_offset": "spec", "offset_to_multiplier": "spec", "time_signal": "spec",
    "corner_table": "observations", "cell_features": "observations", "quad_volume": "observations",
    "actuator_neighbourhoods": "observations", "modular_observations": "observations",
    "global_observations": "observations", "global_action_indices": "observations",
}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CONTROLLER_NAMES", "LEARNABLE_CONTROLLERS", "MIN_MULTIPLIER", "MAX_MULTIPLIER", "N_FEATURES",
    "N_HIDDEN", *_LAZY,
]
