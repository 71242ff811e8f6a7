"""AFPO runs' entry points where they have always been imported from (`from taichi_vox.evo.afpo
import run_evolution`): the lockstep loop now lives in `evo.loop` and serves every search strategy;
AFPO itself is `evo.strategies.afpo`. `run_evolution` with the default `algorithm='afpo'` gives
exactly what it gave before the split (tests/evo/test_strategies_afpo_reference.py).
"""
from __future__ import annotations

from .loop import (GenerationBatch, GenerationProgress, GenerationScores, RunResult, _Run, resolve_controller,
                   run_config_of, run_evolution, simulator_evaluation)
from .strategies.base import WEIGHT_DTYPE

__all__ = ["run_evolution", "GenerationProgress", "RunResult", "GenerationBatch", "GenerationScores",
           "simulator_evaluation", "resolve_controller", "run_config_of", "WEIGHT_DTYPE", "_Run"]
