"""taichi_vox: batched EvoGym-faithful voxel soft-robot simulation and AFPO co-optimisation.

`evaluate` and `EvaluationResult` load the simulator (Taichi, torch) on first use, so that
importing a light part of the package (the `tvox` CLI's option parsing) does not.
"""
from .gym import register_envs as _register_envs

__version__ = "0.1.0"
__all__ = ["evaluate", "EvaluationResult", "__version__"]

_register_envs()  # gymnasium ids taichi_vox/<EvoGym id> (entry points only: no Taichi import)


def __getattr__(name):
    if name in ("evaluate", "EvaluationResult"):
        from . import evaluation

        globals()[name] = value = getattr(evaluation, name)
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
