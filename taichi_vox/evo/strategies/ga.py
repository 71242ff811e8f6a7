"""EvoGym's genetic-algorithm baseline (Bhatia et al. 2021, EvoGym `examples/ga/run.py` with
`utils/algo_utils.py`), with evolved controllers in place of its PPO training.

What EvoGym's GA does (read from those two files; line facts, no code taken):
- P random bodies at the start, no body twice (it resamples a body it has seen);
- each generation every body is scored, the population is sorted by fitness (best first) and
  the first `num_survivors = max(2, ceil(P * percent_survival))` survive, where
  `percent_survival = 0.6 * (E_max - E - 1) / (E_max - 1)` falls linearly from 0.6 to 0 as the
  evaluations made so far, E, approach the budget E_max (`get_percent_survival_evals`);
- the other P - num_survivors places are children: a parent drawn uniformly among the survivors,
  its body mutated (each cell redrawn with probability 0.1), kept only if valid and never seen
  before in the run; survivors are not scored again (their fitness is kept).

Here, with this package's parts: the body mutation is `genome.mutate_body` (the paper's
operator, shared by every strategy so that strategies differ only in what they keep and
propose), redrawn until the child's body is new to the run (at most `MAX_TRIES` draws; then the
last draw is kept, which only tiny bodies ever need). Controllers: EvoGym trains a fresh PPO
controller for every child body; with an evolved controller, a child instead inherits its
parent's controller with the paper's Gaussian mutation (sigma = weight_sigma), so a lineage's
controller adapts across generations while its body changes every generation (`--controller ppo`,
`learn.codesign`, instead trains each child's controller from scratch through `loop.GenerationBatch`,
as EvoGym does; the trained policy then replaces the inherited row). A child's
age is its parent's + 1 (survivors age by one generation too), for the history's age columns.

Budget: taichi_vox runs G generations (`--generations`) for every algorithm. E_max is the largest
budget for which EvoGym's schedule above needs exactly G generations after the initial one
(`schedule`), so the survival share falls from 0.6 at the start to its floor at generation G as
in EvoGym. A GA run is therefore not extended by a larger `--generations` (its whole schedule
would change): resuming with another G is refused in one line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..config import EvolutionConfig
from ..selection import best_order
from .base import Offspring, Population, Strategy, Variation, stack_offspring

LOW, HIGH = 0.0, 0.6  # EvoGym's get_percent_survival_evals bounds
MIN_SURVIVORS = 2
MAX_TRIES = 1000  # body redraws for a child never seen before


def percent_survival(evaluations: int, max_evaluations: int) -> float:
    """EvoGym's survival share after `evaluations` of `max_evaluations` (linear, 0.6 -> 0)."""
    return (max_evaluations - evaluations - 1) / (max_evaluations - 1) * (HIGH - LOW) + LOW


def num_survivors(population: int, evaluations: int, max_evaluations: int) -> int:
    """max(2, ceil(P * percent_survival)): how many of the P scored bodies survive."""
    return max(MIN_SURVIVORS, math.ceil(population * percent_survival(evaluations, max_evaluations)))


def children_per_generation(population: int, max_evaluations: int) -> list[int]:
    """New bodies scored per generation after the initial P under EvoGym's schedule, until the
    budget is spent (the last generation may be cut short)."""
    out, e = [], population
    while e < max_evaluations:
        n = min(population - num_survivors(population, e, max_evaluations), max_evaluations - e)
        out.append(n)
        e += n
    return out


@lru_cache(maxsize=64)
def schedule(population: int, generations: int) -> int:
    """E_max: the largest budget whose schedule takes exactly `generations` generations after the
    initial one (binary search; the generation count does not decrease as the budget grows)."""
    lo, hi = population + 1, population + generations * population  # lo: 1 generation at least
    if len(children_per_generation(population, lo)) > generations:  # pragma: no cover - P >= 3
        raise ValueError(f"no GA budget fits {generations} generations of population {population}")
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if len(children_per_generation(population, mid)) <= generations:
            lo = mid
        else:
            hi = mid - 1
    return lo


class SeenBodies:
    """The run's seen bodies plus those drawn in this generation (a lookup, not a copy)."""

    def __init__(self, seen: dict | None):
        self.before, self.now = seen or {}, set()

    def __contains__(self, key: bytes) -> bool:
        return key in self.before or key in self.now

    def add(self, key: bytes) -> None:
        self.now.add(key)


@dataclass(frozen=True)
class Params:
    population: int  # P
    generations: int  # G
    max_evaluations: int  # E_max = schedule(P, G)


@dataclass
class State:
    population: Population | None = None  # the scored population, best first
    evaluations: int = 0  # bodies scored so far (E)
    seen: dict | None = None  # every body scored in the run, as int64 bytes, in scoring order (no body twice)
    plan: tuple[int, int] = (0, 0)  # (G, E_max) the schedule was made for


class GA(Strategy):
    name = "ga"
    State, Params = State, Params

    @classmethod
    def params(cls, config: EvolutionConfig, n_params: int) -> Params:
        return Params(config.population, config.generations, schedule(config.population, config.generations))

    def init(self, params: Params) -> State:
        return State(plan=(params.generations, params.max_evaluations))

    # ---------------------------------------------------------------- ask

    def parents(self, params: Params, state: State) -> Population:
        """The survivors of the last scored generation: its fittest
        max(2, ceil(P * percent_survival(E))), best first (ties: younger, then newer, as
        everywhere in this package), aged by one generation. They are not scored again."""
        pop = state.population
        keep = pop.take(np.arange(num_survivors(params.population, state.evaluations, params.max_evaluations)))
        keep.ages = keep.ages + 1
        return keep

    def ask(self, params: Params, state: State, generation: int, variation: Variation) -> Offspring:
        """Generation 0: P distinct random bodies. Later: P - survivors children (fewer when the
        budget ends); for each, a survivor drawn uniformly and its body mutated, both redrawn
        until the body is new to the run (run.py's child loop); the child's controller is that
        parent's, mutated, and its age the parent's."""
        seen = SeenBodies(state.seen)
        if state.population is None:
            bodies = []
            for _ in range(params.population):
                for _ in range(MAX_TRIES):
                    body = variation.random_body()
                    if body.tobytes() not in seen:
                        break
                seen.add(body.tobytes())
                bodies.append(body)
            n = params.population
            return Offspring(np.stack(bodies), variation.random_weights(n), np.zeros(n, dtype=np.int64),
                             np.ones(n, dtype=bool))
        parents = self.parents(params, state)
        n_children = min(params.population - len(parents), params.max_evaluations - state.evaluations)
        if n_children < 1:
            raise ValueError(f"the GA's budget of {params.max_evaluations} evaluations is spent")
        bodies, rows, ages = [], [], []
        for _ in range(n_children):
            for _ in range(MAX_TRIES):
                k = int(variation.np_rng.integers(0, len(parents)))
                body = variation.mutate_body(parents.bodies[k])
                if body.tobytes() not in seen:
                    break
            seen.add(body.tobytes())
            bodies.append(body)
            rows.append(variation.mutate_weights(parents.weights[k]))
            ages.append(parents.ages[k])
        return stack_offspring(bodies, rows, ages, [True] * n_children, variation.n_params)

    # ---------------------------------------------------------------- tell

    def tell(self, params: Params, state: State, offspring: Offspring, generation: int,
             variation: Variation) -> State:
        """The new generation is the survivors plus the scored children, sorted best first
        (run.py sorts by fitness); every scored body joins the run's seen bodies."""
        new = offspring.scored()
        pool = new if state.population is None else self.parents(params, state).concat(new)
        seen = dict(state.seen or {})  # one copy of the keys per generation; the arrays are not copied
        seen.update((b.tobytes(), None) for b in np.asarray(new.bodies, dtype=np.int64))
        ranked = pool.take(best_order(pool.fitness, pool.ages, pool.ids))
        return State(ranked, state.evaluations + len(new), seen, state.plan)

    def kept(self, state: State) -> Population:
        return state.population

    # ---------------------------------------------------------------- checkpoint

    def state_meta(self, state: State) -> dict:
        return {"algorithm": self.name, "evaluations": int(state.evaluations), "generations": int(state.plan[0]),
                "max_evaluations": int(state.plan[1])}

    def state_arrays(self, state: State) -> dict:
        shape = (-1, *state.population.bodies.shape[1:])
        return {"seen": np.frombuffer(b"".join(state.seen), dtype=np.int64).reshape(shape).astype(np.int8)}

    def restore(self, params: Params, kept: Population, meta: dict, arrays: dict) -> State:
        if meta.get("algorithm") != self.name:
            raise ValueError("it holds no GA state")
        plan = (int(meta["generations"]), int(meta["max_evaluations"]))
        if plan != (params.generations, params.max_evaluations):
            raise ValueError(f"a GA run's survival schedule is fixed by its generation count ({plan[0]}): "
                             f"resume it with --generations {plan[0]}, not {params.generations}")
        seen = {b.tobytes(): None for b in np.asarray(arrays["seen"], dtype=np.int64)}
        return State(kept, int(meta["evaluations"]), seen, plan)


__all__ = ["GA", "Params", "State", "schedule", "num_survivors", "percent_survival", "children_per_generation"]
