"""Controllers of the co-optimisation experiments: specs, torch reference, observations."""
from .observations import (
    actuator_neighbourhoods,
    cell_features,
    corner_table,
    global_action_indices,
    global_observations,
    modular_observations,
    quad_volume,
)
from .spec import (
    CONTROLLER_NAMES,
    MAX_MULTIPLIER,
    MIN_MULTIPLIER,
    ControllerSpec,
    fixed_offset,
    get_controller,
    mlp_forward,
    offset_to_multiplier,
    output_offset,
    time_signal,
)

__all__ = [
    "CONTROLLER_NAMES", "MIN_MULTIPLIER", "MAX_MULTIPLIER", "ControllerSpec", "get_controller",
    "mlp_forward", "output_offset", "fixed_offset", "offset_to_multiplier", "time_signal",
    "corner_table", "cell_features", "quad_volume", "actuator_neighbourhoods",
    "modular_observations", "global_observations", "global_action_indices",
]
