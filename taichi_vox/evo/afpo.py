"""AFPO brain-body co-optimisation (and controller-only retraining), R runs in lockstep.

Per run and generation g >= 1: every parent makes one offspring (coin: body or controller
mutation; retrain mode: controller only), one random immigrant of age 0 is added, all 17 new
individuals are evaluated, AFPO selects 16 of the 33 and the survivors' ages increase by 1.
Generation 0 evaluates the random initial population (ages 0). All runs' new individuals of a
generation go to the evaluator in ONE call. Each run owns its numpy Generator (bodies, coins,
selection) and torch Generator (weights), both seeded from the run's seed only, and the order
in which a run draws from them does not depend on the other runs: R runs in lockstep give the
same results as the same seeds run one by one. Each generation's history row also records the
survivors' morphological diversity (`diversity.population_diversity`; it draws no random numbers).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd
import torch

from .config import EvolutionConfig
from .diversity import population_diversity
from .genome import mutate_body, mutate_weights, random_body
from .selection import afpo_select, best_order
from .settings import experiment_controller
from .storage import FORMAT_VERSION, Champion, RunDir, RunDirError, RunState, history_frame

WEIGHT_DTYPE = torch.float64


@dataclass(frozen=True)
class GenerationProgress:
    """What the progress callback receives once per lockstep generation."""

    generation: int  # lowest generation reached by the runs advanced in this step
    generations: int  # target
    best_fitness: float  # best over all runs
    best_fitness_per_run: tuple[float, ...]
    generation_per_run: tuple[int, ...]
    evaluations: int  # individuals evaluated in this step
    evaluations_per_second: float
    elapsed: float  # seconds since this call of run_evolution started


@dataclass
class RunResult:
    """Outcome of one run (state after its last completed generation)."""

    seed: int
    run_dir: Path
    generation: int
    champion: Champion
    history: pd.DataFrame
    bodies: np.ndarray
    weights: torch.Tensor
    fitness: np.ndarray
    ages: np.ndarray
    ids: np.ndarray


def resolve_controller(name: str, size: int):
    """taichi_vox.controllers.get_controller(name, grid_shape=(size, size))."""
    from ..controllers import get_controller

    return get_controller(name, grid_shape=(size, size))


def _package_version() -> str:
    try:
        from .. import __version__

        return str(__version__)
    except Exception:  # pragma: no cover
        return "unknown"


def run_config_of(config: EvolutionConfig, seed: int, spec, frozen_body) -> dict:
    """The content of a run's config.json."""
    d = config.run_config(seed)
    d["body"] = None if frozen_body is None else np.asarray(frozen_body).astype(int).tolist()
    if config.source:  # e.g. 'walker5-fixed': the controller whose champion bodies are frozen
        d["source_controller"] = experiment_controller(config.source)
    if config.source_env:  # transfer: a group of its own, apart from retraining in the bodies' own world
        src = d.get("source_controller") or "frozen"
        d["group"] = f"{config.controller} retrained on {src} bodies from {config.source_env}"
    d["n_params"] = int(spec.n_params)
    d["taichi_vox_version"] = _package_version()
    d["format"] = FORMAT_VERSION
    return d


def _default_evaluate(*args, **kwargs):
    from ..evaluation import evaluate

    return evaluate(*args, **kwargs)


class _Run:
    """One AFPO run: its RNG streams, population, champion and history."""

    def __init__(self, config: EvolutionConfig, seed: int, run_dir, spec, frozen_body,
                 state: RunState | None = None):
        self.cfg, self.seed, self.dir, self.spec = config, int(seed), RunDir(run_dir), spec
        self.frozen = None if frozen_body is None else np.asarray(frozen_body, dtype=np.int64)
        self.n_params = int(spec.n_params)
        self.extra = {"seed": self.seed, "experiment": config.experiment}
        self.np_rng = np.random.Generator(np.random.PCG64(self.seed))
        self.torch_gen = torch.Generator(device="cpu")
        self.torch_gen.manual_seed(self.seed)
        self.pending = None
        if state is None:
            self.generation = -1  # initial population not evaluated yet
            self.history: list[dict] = []
            self.evaluations, self.wall_time, self.next_id = 0, 0.0, 0
            self.champion = None
        else:
            self._restore(state)

    @classmethod
    def open(cls, config: EvolutionConfig, seed: int, run_dir, spec, frozen_body) -> "_Run":
        """Check the directory, then build the run (fresh or from its checkpoint)."""
        run_config = run_config_of(config, seed, spec, frozen_body)
        state = RunDir(run_dir).open_run(run_config)
        run = cls(config, seed, run_dir, spec, frozen_body, state)
        run.run_config = run_config
        return run

    # ---------------------------------------------------------------- state

    def _restore(self, s: RunState) -> None:
        P, size = self.cfg.population, self.cfg.size
        if s.bodies.shape != (P, size, size) or s.weights.shape != (P, self.n_params):
            raise RunDirError(
                f"checkpoint in {self.dir.file(RunDir.CHECKPOINT)} holds a population of shape "
                f"{tuple(s.bodies.shape)} / weights {tuple(s.weights.shape)}, expected "
                f"({P}, {size}, {size}) / ({P}, {self.n_params})"
            )
        self.generation = s.generation
        self.bodies, self.weights, self.fitness = s.bodies, s.weights, s.fitness
        self.ages, self.ids, self.next_id = s.ages, s.ids, s.next_id
        self.evaluations, self.wall_time, self.champion = s.evaluations, s.wall_time, s.champion
        self.np_rng.bit_generator.state = s.np_state
        try:
            self.torch_gen.set_state(s.torch_state)
        except Exception as exc:
            raise RunDirError(
                f"corrupt checkpoint file {self.dir.file(RunDir.CHECKPOINT) / 'torch_rng.pt'}: {exc}"
            ) from exc
        self.history = self.dir.read_history(s.generation).to_dict("records")

    def _state(self) -> RunState:
        return RunState(
            generation=self.generation, bodies=self.bodies, weights=self.weights,
            fitness=self.fitness, ages=self.ages, ids=self.ids, next_id=self.next_id,
            evaluations=self.evaluations, wall_time=self.wall_time,
            np_state=self.np_rng.bit_generator.state, torch_state=self.torch_gen.get_state(),
            champion=self.champion,
        )

    def save(self) -> None:
        """History, champion, then the checkpoint (resume truncates history to it)."""
        self.dir.write_history(self.history)
        self.dir.write_champion(self.champion, self.extra)
        self.dir.save_checkpoint(self._state())

    # ---------------------------------------------------------------- new individuals

    def _new_body(self) -> np.ndarray:
        if self.frozen is not None:
            return self.frozen.copy()
        return random_body(self.cfg.size, self.np_rng, self.cfg.mutation_rate)

    def _new_weights(self, n: int) -> torch.Tensor:
        if self.n_params == 0:  # fixed controller: nothing to draw
            return torch.zeros((n, 0), dtype=WEIGHT_DTYPE)
        w = self.spec.init_weights(n, generator=self.torch_gen, dtype=WEIGHT_DTYPE)
        w = torch.as_tensor(w).detach().to(device="cpu", dtype=WEIGHT_DTYPE)
        if tuple(w.shape) != (n, self.n_params):
            raise ValueError(f"init_weights returned shape {tuple(w.shape)}, expected {(n, self.n_params)}")
        return w

    def propose(self):
        """New individuals to evaluate: (bodies list, weights (n, P), ages, ids)."""
        if self.generation < 0:
            n = self.cfg.population
            bodies = [self._new_body() for _ in range(n)]
            weights = self._new_weights(n)
            ages = np.zeros(n, dtype=np.int64)
        else:
            bodies, rows, ages = [], [], []
            for k in range(self.cfg.population):
                if self.frozen is None and self.np_rng.random() < 0.5:
                    bodies.append(mutate_body(self.bodies[k], self.np_rng, self.cfg.mutation_rate))
                    rows.append(self.weights[k].clone())
                else:
                    bodies.append(self.bodies[k].copy())
                    rows.append(mutate_weights(self.weights[k], self.torch_gen, self.cfg.weight_sigma))
                ages.append(self.ages[k])
            bodies.append(self._new_body())  # the random immigrant, age 0
            rows.append(self._new_weights(1)[0])
            ages.append(0)
            weights = torch.stack(rows) if rows else torch.zeros((0, self.n_params), dtype=WEIGHT_DTYPE)
            ages = np.asarray(ages, dtype=np.int64)
        ids = np.arange(self.next_id, self.next_id + len(bodies), dtype=np.int64)
        self.next_id += len(bodies)
        self.pending = (np.stack(bodies).astype(np.int64), weights, ages, ids)
        return self.pending

    def accept(self, fitness: np.ndarray, seconds: float) -> None:
        """Record the pending individuals' fitness, select survivors, log the generation."""
        bodies, weights, ages, ids = self.pending
        self.pending = None
        n_new = len(ids)
        self.evaluations += n_new
        self.wall_time += seconds
        order = best_order(fitness, ages, ids)
        top = int(order[0])
        if self.champion is None or fitness[top] > self.champion.fitness:
            self.champion = Champion(bodies[top].copy(), weights[top].clone(), float(fitness[top]),
                                     self.generation + 1, int(ids[top]))
        if self.generation < 0:
            self.bodies, self.weights, self.fitness, self.ages, self.ids = bodies, weights, fitness, ages, ids
        else:
            all_b = np.concatenate([self.bodies, bodies])
            all_w = torch.cat([self.weights, weights])
            all_f = np.concatenate([self.fitness, fitness])
            all_a = np.concatenate([self.ages, ages])
            all_i = np.concatenate([self.ids, ids])
            keep = afpo_select(all_f, all_a, all_i, self.cfg.population, self.np_rng)
            self.bodies, self.weights = all_b[keep], all_w[torch.as_tensor(keep)]
            self.fitness, self.ages, self.ids = all_f[keep], all_a[keep] + 1, all_i[keep]
        self.generation += 1
        best = int(best_order(self.fitness, self.ages, self.ids)[0])
        self.history.append({
            "generation": self.generation,
            "best_fitness": float(self.fitness[best]),
            "median_fitness": float(np.median(self.fitness)),
            "best_age": int(self.ages[best]),
            "best_id": int(self.ids[best]),
            "evaluations": int(self.evaluations),
            "wall_time": float(self.wall_time),
            **population_diversity(self.bodies, self.fitness, self.ages, self.ids),
        })

    def result(self) -> RunResult:
        return RunResult(
            seed=self.seed, run_dir=self.dir.path, generation=self.generation, champion=self.champion,
            history=history_frame(self.history), bodies=self.bodies, weights=self.weights,
            fitness=self.fitness, ages=self.ages, ids=self.ids,
        )


def _check_frozen_bodies(config: EvolutionConfig, bodies):
    from ..envs.bodies import body_problem

    if config.mode != "retrain":
        if bodies is not None:
            raise ValueError("bodies are given only in mode 'retrain'")
        return [None] * len(config.seeds)
    if bodies is None or len(bodies) != len(config.seeds):
        n = "none" if bodies is None else len(bodies)
        raise ValueError(f"mode 'retrain' needs one body per seed ({len(config.seeds)}), got {n}")
    out = []
    for k, b in enumerate(bodies):
        b = np.asarray(b)
        if b.shape != (config.size, config.size):
            raise ValueError(f"retrain body {k} has shape {b.shape}, expected {(config.size, config.size)}")
        problem = body_problem(b)
        if problem is not None:
            raise ValueError(f"retrain body {k} {problem}")
        out.append(b.astype(np.int64))
    return out


def run_evolution(
    config: EvolutionConfig,
    run_dirs: Sequence,
    *,
    bodies: Sequence | None = None,
    evaluate: Callable | None = None,
    controller_spec=None,
    progress: Callable[[GenerationProgress], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[RunResult]:
    """Run (or resume) one AFPO run per seed of `config`, all in lockstep, to `config.generations`.

    run_dirs: one directory per seed (see `default_run_dirs`); an existing directory of the same
    configuration is resumed from its checkpoint, one of another configuration is refused.
    bodies: mode 'retrain' only, one frozen body per seed.
    evaluate: called once per generation as evaluate(bodies, env=, controller=, steps=, arch=,
    precision=[, weights=(N, P) float64 tensor for learnable controllers]) and must return an
    object with `.fitness` (N,); default taichi_vox.evaluate.
    controller_spec: object with `.n_params` and `.init_weights(n, generator=, dtype=)`;
    default taichi_vox.controllers.get_controller(config.controller, grid_shape=(size, size)).
    progress: called after every generation with a GenerationProgress.
    should_stop: polled after every generation; when it returns True every run is checkpointed
    and the function returns early (rerunning resumes). The CLI sets it from Ctrl-C.
    """
    config.validate()
    run_dirs = [Path(d) for d in run_dirs]
    if len(run_dirs) != len(config.seeds):
        raise ValueError(f"need one run directory per seed: {len(config.seeds)} seeds, {len(run_dirs)} dirs")
    if len({d.resolve() for d in run_dirs}) != len(run_dirs):
        raise ValueError("run directories must be distinct")
    frozen = _check_frozen_bodies(config, bodies)
    spec = controller_spec if controller_spec is not None else resolve_controller(config.controller, config.size)
    if config.controller == "fixed" and int(spec.n_params) != 0:
        raise ValueError("the fixed controller must have 0 parameters")
    if config.controller != "fixed" and int(spec.n_params) <= 0:
        raise ValueError(f"controller {config.controller!r} has no parameters to optimise")
    evaluate = evaluate if evaluate is not None else _default_evaluate
    # check every directory before writing to any of them
    runs = [_Run.open(config, s, d, spec, b) for s, d, b in zip(config.seeds, run_dirs, frozen)]
    for r in runs:
        r.dir.write_run_config(r.run_config)

    G = config.generations
    started = time.perf_counter()
    active = [r for r in runs if r.generation < G]
    while active:
        t0 = time.perf_counter()
        proposals = [r.propose() for r in active]
        all_bodies = [b for p in proposals for b in p[0]]
        kwargs = dict(env=config.env, controller=config.controller, steps=config.steps,
                      arch=config.arch, precision=config.precision)
        if config.controller != "fixed":
            kwargs["weights"] = torch.cat([p[1] for p in proposals])
        fitness = np.asarray(evaluate(all_bodies, **kwargs).fitness, dtype=np.float64).reshape(-1)
        if fitness.shape != (len(all_bodies),):
            raise ValueError(f"evaluate returned {fitness.shape[0]} fitness values for {len(all_bodies)} bodies")
        fitness = np.where(np.isnan(fitness), -np.inf, fitness)  # a NaN never wins selection
        seconds = time.perf_counter() - t0
        start = 0
        for r, p in zip(active, proposals):
            n = len(p[3])
            r.accept(fitness[start:start + n], seconds)
            start += n
            if r.generation % config.checkpoint_every == 0 or r.generation == G:
                r.save()
        if progress is not None:
            best = tuple(float(r.history[-1]["best_fitness"]) for r in runs if r.history)
            progress(GenerationProgress(
                generation=min(r.generation for r in active), generations=G,
                best_fitness=max(best), best_fitness_per_run=best,
                generation_per_run=tuple(r.generation for r in runs),
                evaluations=len(all_bodies),
                evaluations_per_second=len(all_bodies) / max(seconds, 1e-12),
                elapsed=time.perf_counter() - started,
            ))
        active = [r for r in active if r.generation < G]
        if active and should_stop is not None and should_stop():
            for r in active:
                r.save()
            break
    return [r.result() for r in runs]
