"""taichi_vox: batched EvoGym-faithful voxel soft-robot simulation and AFPO co-optimisation.

`evaluate` and `EvaluationResult` load the simulator (Taichi, torch) on first use, so that
importing a light part of the package (the `tvox` CLI's option parsing) does not.

EvoGym's top-level utility names (``from evogym import sample_robot``) are here under the same
names, loaded on first use too: `sample_robot`, `get_full_connectivity`, `is_connected`,
`has_actuator`, `draw`, `get_uniform`, `VOXEL_TYPES`, `BASELINE_ENV_NAMES` (see
`envs.body_utils`), plus `load_robot` for bodies saved as EvoGym's examples save them; and
EvoGym's simulator API (``from evogym import EvoWorld, EvoSim, EvoViewer``): `EvoWorld`,
`WorldObject`, `EvoSim`, `EvoViewer` (see `evogym_api`), and `register_task` (a custom task
from the kernel's catalogue, `evogym_api.tasks`).
"""
from .gym import register_envs as _register_envs

__version__ = "0.1.0"
# name -> (module, attribute): resolved on first access (module __getattr__)
_LAZY = {
    "evaluate": (".evaluation", "evaluate"),
    "EvaluationResult": (".evaluation", "EvaluationResult"),
    **{name: (".envs.body_utils", name) for name in (
        "VOXEL_TYPES", "get_uniform", "draw", "sample_robot", "is_connected", "has_actuator",
        "get_full_connectivity", "load_robot", "BASELINE_ENV_NAMES")},
    "EvoWorld": (".envs.evo_world", "EvoWorld"),
    "WorldObject": (".envs.evo_world", "WorldObject"),
    "EvoSim": (".evogym_api.sim", "EvoSim"),
    "EvoViewer": (".evogym_api.viewer", "EvoViewer"),
    "register_task": (".evogym_api.tasks", "register_task"),
}
__all__ = [*_LAZY, "__version__"]

_register_envs()  # gymnasium ids taichi_vox/<EvoGym id> (entry points only: no Taichi import)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        globals()[name] = value = getattr(importlib.import_module(module, __name__), attr)
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
