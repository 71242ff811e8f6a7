"""What every search strategy shares: the population arrays, the variation operators bound to a
run's random streams, and the ask/tell interface.

A strategy decides how new individuals are proposed (`ask`) and what is kept once they are scored
(`tell`); the loop (`evo.loop`) does everything else: it evaluates all runs' new individuals in
one call per generation, numbers them (ids), tracks the champion, writes history and checkpoints.
Like evosax and pyribs, a strategy is stateless: its `Params` come from the run's
`EvolutionConfig`, its `State` is a dataclass the loop holds and checkpoints (`state_arrays` /
`state_meta` -> `RunState.strategy_*` -> `storage`).

Random numbers: each run owns one numpy Generator (bodies, coins, selection) and one torch
Generator (weights), seeded from the run's seed only, and reaches them through `Variation`. A
strategy draws from them in an order that depends on its own run only, so lockstep runs equal
single runs and a resumed run equals an uninterrupted one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from ..config import EvolutionConfig
from ..genome import mutate_body, mutate_weights, random_body

WEIGHT_DTYPE = torch.float64


@dataclass
class Population:
    """Individuals as parallel arrays: bodies (n, s, s) int64, weights (n, n_params) float64,
    fitness (n,) float64, ages (n,) int64, ids (n,) int64."""

    bodies: np.ndarray
    weights: torch.Tensor
    fitness: np.ndarray
    ages: np.ndarray
    ids: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    def take(self, index) -> "Population":
        """The individuals at `index` (an int array), in that order."""
        index = np.asarray(index, dtype=np.int64)
        return Population(self.bodies[index], self.weights[torch.as_tensor(index)], self.fitness[index],
                          self.ages[index], self.ids[index])

    def concat(self, other: "Population") -> "Population":
        return Population(np.concatenate([self.bodies, other.bodies]), torch.cat([self.weights, other.weights]),
                          np.concatenate([self.fitness, other.fitness]), np.concatenate([self.ages, other.ages]),
                          np.concatenate([self.ids, other.ids]))


@dataclass
class Offspring:
    """New individuals a strategy asks to have scored. `ids` and `fitness` are filled by the loop;
    `body_mutated[k]` says whether individual k's body is new (a body mutation or a random
    individual), which innovation protection reads."""

    bodies: np.ndarray  # (n, s, s) int64
    weights: torch.Tensor  # (n, n_params) float64
    ages: np.ndarray  # (n,) int64
    body_mutated: np.ndarray  # (n,) bool
    ids: np.ndarray | None = None
    fitness: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ages)

    def scored(self) -> Population:
        """The offspring with their ids and fitness, as a Population."""
        return Population(self.bodies, self.weights, self.fitness, self.ages, self.ids)


class Variation:
    """The genome operators (`evo.genome`) bound to one run's random streams and parameters.

    `frozen_body` (mode 'retrain'): every new body is a copy of it and no body is ever mutated.
    """

    def __init__(self, config: EvolutionConfig, spec, frozen_body, np_rng: np.random.Generator,
                 torch_gen: torch.Generator):
        self.size, self.rate, self.sigma = config.size, config.mutation_rate, config.weight_sigma
        self.spec, self.n_params = spec, int(spec.n_params)
        self.frozen = None if frozen_body is None else np.asarray(frozen_body, dtype=np.int64)
        self.np_rng, self.torch_gen = np_rng, torch_gen

    @property
    def bodies_evolve(self) -> bool:
        return self.frozen is None

    def random_body(self) -> np.ndarray:
        """A random valid body (the frozen body in retrain mode; draws nothing then)."""
        if self.frozen is not None:
            return self.frozen.copy()
        return random_body(self.size, self.np_rng, self.rate)

    def random_weights(self, n: int) -> torch.Tensor:
        """n fresh controller rows from the controller's own initialisation (nothing for 'fixed')."""
        if self.n_params == 0:  # fixed controller: nothing to draw
            return torch.zeros((n, 0), dtype=WEIGHT_DTYPE)
        w = self.spec.init_weights(n, generator=self.torch_gen, dtype=WEIGHT_DTYPE)
        w = torch.as_tensor(w).detach().to(device="cpu", dtype=WEIGHT_DTYPE)
        if tuple(w.shape) != (n, self.n_params):
            raise ValueError(f"init_weights returned shape {tuple(w.shape)}, expected {(n, self.n_params)}")
        return w

    def mutate_body(self, body: np.ndarray) -> np.ndarray:
        return mutate_body(body, self.np_rng, self.rate)

    def mutate_weights(self, row: torch.Tensor) -> torch.Tensor:
        return mutate_weights(row, self.torch_gen, self.sigma)

    def body_or_controller(self, body: np.ndarray, row: torch.Tensor) -> tuple[np.ndarray, torch.Tensor, bool]:
        """The paper's offspring: a fair coin mutates the body (controller copied) or the
        controller (body copied); with a frozen body no coin is tossed and the controller mutates.
        Returns (body, weight row, whether the body was mutated)."""
        if self.frozen is None and self.np_rng.random() < 0.5:
            return self.mutate_body(body), row.clone(), True
        return body.copy(), self.mutate_weights(row), False

    def random_offspring(self, n: int) -> Offspring:
        """n random individuals of age 0 (the initial population): n bodies, then n weight rows."""
        bodies = np.stack([self.random_body() for _ in range(n)]).astype(np.int64)
        return Offspring(bodies, self.random_weights(n), np.zeros(n, dtype=np.int64),
                         np.full(n, self.frozen is None))


def stack_offspring(bodies: list, rows: list, ages: list, body_mutated: list, n_params: int) -> Offspring:
    """Offspring from per-individual lists."""
    weights = torch.stack(rows) if rows else torch.zeros((0, n_params), dtype=WEIGHT_DTYPE)
    return Offspring(np.stack(bodies).astype(np.int64), weights, np.asarray(ages, dtype=np.int64),
                     np.asarray(body_mutated, dtype=bool))


class Strategy:
    """A search strategy: `init`, `ask`, `tell` on a State (see the module docstring).

    `generation` is the generation the asked-for individuals belong to (0 = the initial ones).
    Subclasses set `name`, `State`, `Params` and implement the five methods below.
    """

    name: ClassVar[str]

    @classmethod
    def params(cls, config: EvolutionConfig, n_params: int):
        """The strategy's Params from the run's configuration and its controller's parameter count."""
        raise NotImplementedError

    def init(self, params) -> object:
        """A fresh State before generation 0."""
        raise NotImplementedError

    def ask(self, params, state, generation: int, variation: Variation) -> Offspring:
        raise NotImplementedError

    def tell(self, params, state, offspring: Offspring, generation: int, variation: Variation) -> object:
        """The State after scoring `offspring` (its ids and fitness are set)."""
        raise NotImplementedError

    def kept(self, state) -> Population:
        """The individuals the strategy keeps now (survivors or archive elites): the history's
        statistics and diversity are computed over them, and the checkpoint stores them."""
        raise NotImplementedError

    # ---------------------------------------------------------------- optional

    def history_columns(self, params, state) -> dict:
        """Extra per-generation history columns (float); none by default."""
        return {}

    def state_meta(self, state) -> dict:
        """JSON-able part of the State the population does not hold (checkpointed)."""
        return {}

    def state_arrays(self, state) -> dict:
        """Named arrays of the State the population does not hold (checkpointed)."""
        return {}

    def restore(self, params, kept: Population, meta: dict, arrays: dict) -> object:
        """The State back from what `kept`, `state_meta` and `state_arrays` saved."""
        raise NotImplementedError


__all__ = ["Population", "Offspring", "Variation", "Strategy", "stack_offspring", "WEIGHT_DTYPE"]
