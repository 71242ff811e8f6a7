"""taichi_vox: batched EvoGym-faithful voxel soft-robot simulation and AFPO co-optimisation."""
from .evaluation import EvaluationResult, evaluate

__version__ = "0.1.0"
__all__ = ["evaluate", "EvaluationResult", "__version__"]
