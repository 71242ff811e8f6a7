"""AFPO brain-body co-optimisation of voxel soft robots (Mertan & Cheney, EuroGP 2024).

- `EvolutionConfig`, `default_run_dirs`: what to run and where.
- `run_evolution`: R seeds in lockstep, one evaluate call per generation, checkpoint/resume.
- `RunDir`: reads and writes a run directory (`RunDirError` names a damaged file).
- `settings`: setting names ('W5') and experiment names ('walker5-fixed'), built in one place.
- `afpo_select`, `pareto_levels`, `dominance_matrix`: the selection, as pure functions.
- `mutate_body`, `random_body`, `mutate_weights`, `body_is_valid`, `shift_bottom_left`: genome.
"""
from .afpo import GenerationProgress, RunResult, resolve_controller, run_evolution
from .config import MODES, EvolutionConfig, default_run_dirs
from .genome import (body_is_valid, is_bottom_left, mutate_body, mutate_weights, random_body,
                     shift_bottom_left)
from .selection import (afpo_select, best_order, dominance_matrix, pareto_levels, rank_weight,
                        sample_by_rank)
from .storage import Champion, RunDir, RunDirError, RunState

__all__ = [
    "EvolutionConfig", "default_run_dirs", "run_evolution", "GenerationProgress", "RunResult",
    "resolve_controller", "MODES",
    "body_is_valid", "is_bottom_left", "mutate_body", "mutate_weights", "random_body",
    "shift_bottom_left",
    "afpo_select", "best_order", "dominance_matrix", "pareto_levels", "rank_weight", "sample_by_rank",
    "Champion", "RunDir", "RunDirError", "RunState",
]
