"""Search strategies, one module each, all run by the same lockstep loop (`evo.loop`).

| name | module | keeps | proposes |
|---|---|---|---|
| afpo | `afpo` | P survivors on the (fitness, age) Pareto front | one offspring per parent (body or controller mutation) + one random immigrant |
| innovation-protection | `innovation_protection` | as AFPO | as AFPO, but a body mutation resets the offspring's age to 0 |
| map-elites | `map_elites` | a grid archive over (actuator fraction, voxel count): the best individual per cell | P + 1 offspring of uniformly drawn elites (body or controller mutation) |
| ga | `ga` | EvoGym's GA: the fittest survivors, a share that falls over the run | mutated bodies of uniformly drawn survivors, never a body seen before |

`base` holds the shared parts (Population, Offspring, Variation, the Strategy interface). Names come
from `settings.ALGORITHM_NAMES`.
"""
from __future__ import annotations

from ..settings import ALGORITHM_NAMES
from .afpo import AFPO
from .base import Offspring, Population, Strategy, Variation
from .ga import GA
from .innovation_protection import InnovationProtection
from .map_elites import MapElites

STRATEGIES = {s.name: s for s in (AFPO, InnovationProtection, MapElites, GA)}
if tuple(STRATEGIES) != ALGORITHM_NAMES:  # pragma: no cover - guards a new strategy's registration
    raise ImportError(f"strategies {tuple(STRATEGIES)} differ from settings.ALGORITHM_NAMES {ALGORITHM_NAMES}")


def get_strategy(name: str) -> Strategy:
    """The strategy called `name` (ValueError, one line, for an unknown name)."""
    if name not in STRATEGIES:
        raise ValueError(f"unknown algorithm {name!r}: expected one of {', '.join(ALGORITHM_NAMES)}")
    return STRATEGIES[name]()


__all__ = ["STRATEGIES", "get_strategy", "Strategy", "Population", "Offspring", "Variation", "AFPO",
           "InnovationProtection", "MapElites", "GA"]
