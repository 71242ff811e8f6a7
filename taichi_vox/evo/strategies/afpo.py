"""AFPO, age-fitness Pareto optimisation (Schmidt & Lipson 2011), as Mertan & Cheney (EuroGP 2024)
run it for brain-body co-optimisation.

Protocol (`../shared/spec/`, the paper's §3): P parents; each generation every parent makes one
offspring (a fair coin mutates its body or its controller), one random immigrant of age 0 joins,
the P + 1 new individuals are scored, and the P survivors of the 2P + 1 are chosen on the Pareto
front of (fitness up, age down) (`selection.afpo_select`); survivors' ages then increase by 1.
An offspring inherits its parent's age. Generation 0 scores P random individuals (age 0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import EvolutionConfig
from ..selection import afpo_select
from .base import Offspring, Population, Strategy, Variation, stack_offspring


@dataclass(frozen=True)
class Params:
    population: int  # P


@dataclass
class State:
    population: Population | None = None  # None before generation 0


class AFPO(Strategy):
    name = "afpo"
    State, Params = State, Params

    @classmethod
    def params(cls, config: EvolutionConfig, n_params: int) -> Params:
        return Params(population=config.population)

    def init(self, params: Params) -> State:
        return State()

    # ---------------------------------------------------------------- ask

    def offspring_age(self, parent_age: int, body_mutated: bool) -> int:
        """An offspring inherits its parent's age (AFPO; innovation protection overrides this)."""
        return int(parent_age)

    def ask(self, params: Params, state: State, generation: int, variation: Variation) -> Offspring:
        """Generation 0: P random individuals. Later: one offspring per parent, in parent order,
        then the random immigrant (age 0)."""
        if state.population is None:
            return variation.random_offspring(params.population)
        pop = state.population
        bodies, rows, ages, mutated = [], [], [], []
        for k in range(len(pop)):
            body, row, body_mutated = variation.body_or_controller(pop.bodies[k], pop.weights[k])
            bodies.append(body)
            rows.append(row)
            ages.append(self.offspring_age(pop.ages[k], body_mutated))
            mutated.append(body_mutated)
        bodies.append(variation.random_body())  # the random immigrant, age 0
        rows.append(variation.random_weights(1)[0])
        ages.append(0)
        mutated.append(variation.bodies_evolve)
        return stack_offspring(bodies, rows, ages, mutated, variation.n_params)

    # ---------------------------------------------------------------- tell

    def tell(self, params: Params, state: State, offspring: Offspring, generation: int,
             variation: Variation) -> State:
        """Generation 0 keeps every initial individual; later, AFPO selection over parents and
        offspring, then every survivor ages by one generation."""
        new = offspring.scored()
        if state.population is None:
            return State(new)
        pool = state.population.concat(new)
        keep = afpo_select(pool.fitness, pool.ages, pool.ids, params.population, variation.np_rng)
        survivors = pool.take(keep)
        survivors.ages = survivors.ages + 1
        return State(survivors)

    def kept(self, state: State) -> Population:
        return state.population

    def restore(self, params: Params, kept: Population, meta: dict, arrays: dict) -> State:
        if len(kept) != params.population:
            raise ValueError(f"holds {len(kept)} individuals, expected a population of {params.population}")
        return State(kept)


__all__ = ["AFPO", "Params", "State"]
