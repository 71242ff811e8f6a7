"""MAP-Elites (Mouret & Clune 2015, "Illuminating search spaces by mapping elites") over
morphology descriptors, body and controller kept together as one elite, as in the
quality-diversity archives of body-controller pairs of Mertan & Cheney (GECCO 2024).

Archive: a pyribs `GridArchive` (the `ribs` package). Each elite is the best individual found
for one cell of a grid over two descriptors of its body:

| descriptor | value | bins |
|---|---|---|
| actuator fraction | actuator voxels (materials 3, 4) / filled voxels, in [0, 1] | `ACTUATOR_BINS` = 10 equal bins |
| voxel count | filled voxels, from the smallest valid body (20 % of s x s, `genome.MIN_FILL`) to s x s | one bin per count (21 for 5x5 bodies, 8 for 3x3) |

Why these two: they say what kind of body it is (how much of it can move, how big it is) and
not how well it does, they are cheap, exact integers / ratios of the stored matrix, and the
number of voxels scales the grid with the body size without empty rows of impossible counts.
The paper's bodies all fit (any valid body has a voxel count in range); a pure-actuator body
lies in the last actuator bin.

Per generation (Mouret & Clune's loop, with the paper's variation): generation 0 scores P random
individuals; every later generation draws P + 1 parents uniformly (with replacement) among the
elites, each makes one offspring with the paper's coin (body or controller mutation), and the
P + 1 offspring are scored and offered to the archive. P + 1 keeps AFPO's evaluations per
generation, so the algorithms compare at equal budgets. An offspring enters its cell when the
cell is empty or it is strictly fitter than the cell's elite (pyribs' rule; within one batch
the fittest offspring for a cell wins); a non-finite fitness is never inserted.

Why not pyribs' emitters and scheduler: they propose real-valued vectors (Gaussian, iso-line,
CMA-ES); a body is a discrete matrix that must stay connected, so proposals use this package's
operators (`Variation`) and the run's own random streams, which keep lockstep runs and resumes
exact. pyribs' archive draws no random numbers in `add`.

Age: generations since the elite's lineage began with a random individual (offspring inherit
their parent's birth generation). History columns: `archive_coverage` (filled cells / cells) and
`qd_score` (pyribs' QD score: the sum of the elites' fitness, offset 0, so negative-fitness
elites lower it). The checkpoint stores the elites (as the population, in cell order) with their
cells and birth generations; resuming re-inserts them into an empty archive, which restores it
exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..config import EvolutionConfig
from ..genome import ACTUATORS, MIN_FILL
from .base import WEIGHT_DTYPE, Offspring, Population, Strategy, Variation, stack_offspring

ACTUATOR_BINS = 10


@dataclass(frozen=True)
class Params:
    population: int  # P: P random individuals at generation 0, P + 1 offspring afterwards
    size: int  # bodies are size x size
    n_params: int  # controller parameters per individual

    @property
    def min_voxels(self) -> int:
        return math.ceil(MIN_FILL * self.size * self.size - 1e-9)

    @property
    def dims(self) -> tuple[int, int]:
        return ACTUATOR_BINS, self.size * self.size - self.min_voxels + 1

    @property
    def ranges(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return (0.0, 1.0), (self.min_voxels - 0.5, self.size * self.size + 0.5)


@dataclass
class State:
    archive: object = None  # ribs.archives.GridArchive; None before generation 0
    generation: int = -1  # the last generation told
    elites: Population | None = None  # the archive decoded, in cell order
    cells: np.ndarray | None = None  # each elite's cell index
    born: np.ndarray | None = None  # each elite's lineage birth generation


def descriptors(bodies: np.ndarray) -> np.ndarray:
    """(n, 2) float64: actuator fraction and voxel count of each body (module docstring)."""
    bodies = np.asarray(bodies)
    filled = (bodies != 0).sum(axis=(1, 2)).astype(np.float64)
    actuators = np.isin(bodies, ACTUATORS).sum(axis=(1, 2)).astype(np.float64)
    return np.stack([actuators / np.maximum(filled, 1.0), filled], axis=1)


def new_archive(params: Params):
    """An empty GridArchive: solutions are body cells then weights, as float64 (exact for both)."""
    from ribs.archives import GridArchive

    return GridArchive(solution_dim=params.size * params.size + params.n_params, dims=list(params.dims),
                       ranges=list(params.ranges), dtype=np.float64,
                       extra_fields={"ident": ((), np.int64), "born": ((), np.int64)})


def decoded(params: Params, archive, generation: int) -> State:
    """The State of `archive` after `generation`: its elites in cell order, decoded."""
    data = archive.data()
    order = np.argsort(data["index"], kind="stable")
    sol = data["solution"][order]
    s2 = params.size * params.size
    bodies = np.rint(sol[:, :s2]).astype(np.int64).reshape(-1, params.size, params.size)
    weights = torch.from_numpy(np.ascontiguousarray(sol[:, s2:])).to(WEIGHT_DTYPE)
    born = data["born"][order].astype(np.int64)
    elites = Population(bodies, weights, data["objective"][order].astype(np.float64),
                        (generation - born).astype(np.int64), data["ident"][order].astype(np.int64))
    return State(archive, generation, elites, data["index"][order].astype(np.int64), born)


def insert(archive, offspring: Offspring, generation: int) -> np.ndarray:
    """Offer scored individuals to the archive; pyribs' add statuses (0 not added, 1 improved a
    cell, 2 filled a new cell), 0 for a non-finite fitness (never inserted)."""
    status = np.zeros(len(offspring), dtype=np.int64)
    ok = np.isfinite(offspring.fitness)
    if ok.any():
        n = len(offspring)
        sol = np.concatenate([offspring.bodies.reshape(n, -1).astype(np.float64),
                              offspring.weights.numpy().reshape(n, -1)], axis=1)
        born = generation - np.asarray(offspring.ages, dtype=np.int64)
        add = archive.add(sol[ok], offspring.fitness[ok], descriptors(offspring.bodies[ok]),
                          ident=offspring.ids[ok], born=born[ok])
        status[ok] = add["status"]
    return status


class MapElites(Strategy):
    name = "map-elites"
    State, Params = State, Params

    @classmethod
    def params(cls, config: EvolutionConfig, n_params: int) -> Params:
        return Params(population=config.population, size=config.size, n_params=int(n_params))

    def init(self, params: Params) -> State:
        return State()

    # ---------------------------------------------------------------- ask

    def choose_parents(self, n_elites: int, n: int, variation: Variation) -> np.ndarray:
        """Parents drawn uniformly with replacement among the elites (Mouret & Clune 2015, alg. 1)."""
        return variation.np_rng.integers(0, n_elites, size=n)

    def ask(self, params: Params, state: State, generation: int, variation: Variation) -> Offspring:
        """Generation 0: P random individuals; later P + 1 offspring of uniformly drawn elites,
        each inheriting its parent's lineage birth (so its age)."""
        if state.archive is None:
            return variation.random_offspring(params.population)
        pop = state.elites
        bodies, rows, ages, mutated = [], [], [], []
        for k in self.choose_parents(len(pop), params.population + 1, variation):
            body, row, body_mutated = variation.body_or_controller(pop.bodies[k], pop.weights[k])
            bodies.append(body)
            rows.append(row)
            ages.append(generation - state.born[k])
            mutated.append(body_mutated)
        return stack_offspring(bodies, rows, ages, mutated, variation.n_params)

    # ---------------------------------------------------------------- tell

    def tell(self, params: Params, state: State, offspring: Offspring, generation: int,
             variation: Variation) -> State:
        """Offer the offspring to the archive (a new cell, or strictly fitter than its elite)."""
        archive = state.archive if state.archive is not None else new_archive(params)
        insert(archive, offspring, generation)
        if archive.stats.num_elites == 0:
            raise ValueError("map-elites: no individual of generation 0 has a finite fitness")
        return decoded(params, archive, generation)

    def kept(self, state: State) -> Population:
        return state.elites

    def history_columns(self, params: Params, state: State) -> dict:
        stats = state.archive.stats
        return {"archive_coverage": float(stats.coverage), "qd_score": float(stats.qd_score)}

    # ---------------------------------------------------------------- checkpoint

    def state_meta(self, state: State) -> dict:
        return {"algorithm": self.name, "generation": int(state.generation)}

    def state_arrays(self, state: State) -> dict:
        return {"cells": state.cells, "born": state.born}

    def restore(self, params: Params, kept: Population, meta: dict, arrays: dict) -> State:
        """Re-insert the stored elites into an empty archive; each must refill its stored cell."""
        if meta.get("algorithm") != self.name:
            raise ValueError("it holds no MAP-Elites archive")
        generation = int(meta["generation"])
        born = np.asarray(arrays["born"], dtype=np.int64)
        elites = Offspring(kept.bodies, kept.weights, generation - born, np.zeros(len(kept), dtype=bool),
                           kept.ids, kept.fitness)
        archive = new_archive(params)
        status = insert(archive, elites, generation)
        state = decoded(params, archive, generation)
        if not (status == 2).all() or not np.array_equal(state.cells, np.asarray(arrays["cells"], dtype=np.int64)):
            raise ValueError("its elites do not refill their stored cells")
        return state


__all__ = ["MapElites", "Params", "State", "descriptors", "new_archive", "insert", "decoded", "ACTUATOR_BINS"]
