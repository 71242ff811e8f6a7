"""The lockstep loop every search strategy runs in: R runs (one per seed), one evaluation per
generation for all runs' new individuals, champions, history, checkpoints and resume.

Per generation: every active run's strategy proposes its new individuals (`Strategy.ask`), the
loop numbers them (ids), hands ALL runs' new individuals to `evaluate_generation` in ONE call
(one kernel call by default), gives each run its slice of the scores (`Strategy.tell`), updates
the run's champion (best individual ever scored), appends a history row computed over what the
strategy keeps (survivors or archive elites: best/median fitness, best age and id, cumulative
evaluations and wall time, `diversity.population_diversity`, then the strategy's own columns)
and checkpoints every `checkpoint_every` generations through `storage.RunDir`.

Each run owns its numpy Generator (bodies, coins, selection) and torch Generator (weights), both
seeded from the run's seed only, and the order in which a run draws from them does not depend on
the other runs: R runs in lockstep give the same results as the same seeds run one by one, and a
run resumed from a checkpoint gives the same results as one that never stopped.

Evaluation is one replaceable step (`evaluate_generation`, see `GenerationBatch`): the default
scores the proposed controllers in the simulator; a learning inner loop (PPO, `--controller ppo`)
can train each new individual's controller there and return the trained weights, which are then
what the strategy keeps.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd
import torch

from ..controllers.constants import PPO_CONTROLLER
from .config import EvolutionConfig
from .diversity import population_diversity
from .selection import best_order
from .settings import DEFAULT_ALGORITHM, experiment_algorithm, experiment_controller
from .storage import FORMAT_VERSION, Champion, RunDir, RunDirError, RunState, history_frame
from .strategies import get_strategy
from .strategies.base import WEIGHT_DTYPE, Population, Variation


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
    """Outcome of one run (state after its last completed generation; the population is what
    its strategy keeps: AFPO's survivors, MAP-Elites' archive elites)."""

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


# ---------------------------------------------------------------- evaluation, the replaceable step

@dataclass(frozen=True)
class GenerationBatch:
    """All active runs' new individuals of one lockstep generation, concatenated run by run.

    `runs[j]` is (seed, generation being made, slice of the rows that are that run's), so an
    evaluator that needs per-run randomness (a PPO inner loop) can seed it from (seed, generation)
    and stay independent of which other runs share the batch.
    """

    config: EvolutionConfig
    bodies: list  # N (s, s) int64 matrices
    weights: torch.Tensor  # (N, n_params) float64, the proposed controllers
    runs: tuple  # ((seed, generation, slice), ...)


@dataclass
class GenerationScores:
    """What evaluating a batch returns: fitness (N,) and, optionally, the controllers the
    evaluation ended with (N, n_params), e.g. after training; None keeps the proposed ones."""

    fitness: np.ndarray
    weights: torch.Tensor | None = None


EvaluateGeneration = Callable[[GenerationBatch], GenerationScores]


def _default_evaluate(*args, **kwargs):
    from ..evaluation import evaluate

    return evaluate(*args, **kwargs)


def simulator_evaluation(evaluate: Callable | None = None) -> EvaluateGeneration:
    """The default step: one call evaluate(bodies, env=, controller=, steps=, arch=, precision=
    [, weights=]) for the whole batch (taichi_vox.evaluate unless given); controllers unchanged."""
    evaluate = evaluate if evaluate is not None else _default_evaluate

    def evaluate_generation(batch: GenerationBatch) -> GenerationScores:
        c = batch.config
        kwargs = dict(env=c.env, controller=c.controller, steps=c.steps, arch=c.arch, precision=c.precision)
        if c.controller != "fixed":
            kwargs["weights"] = batch.weights
        return GenerationScores(np.asarray(evaluate(batch.bodies, **kwargs).fitness, dtype=np.float64))

    return evaluate_generation


def _checked_scores(scores: GenerationScores, batch: GenerationBatch) -> tuple[np.ndarray, torch.Tensor]:
    n = len(batch.bodies)
    fitness = np.asarray(scores.fitness, dtype=np.float64).reshape(-1)
    if fitness.shape != (n,):
        raise ValueError(f"evaluate returned {fitness.shape[0]} fitness values for {n} bodies")
    fitness = np.where(np.isnan(fitness), -np.inf, fitness)  # a NaN never wins selection
    weights = batch.weights
    if scores.weights is not None:
        weights = torch.as_tensor(scores.weights).detach().to(device="cpu", dtype=WEIGHT_DTYPE)
        if tuple(weights.shape) != tuple(batch.weights.shape):
            raise ValueError(f"evaluate returned weights of shape {tuple(weights.shape)}, "
                             f"expected {tuple(batch.weights.shape)}")
    return fitness, weights


# ---------------------------------------------------------------- one run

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


def run_config_of(config: EvolutionConfig, seed: int, spec, frozen_body, extra: dict | None = None) -> dict:
    """The content of a run's config.json (`extra`: entries an evaluation step adds, e.g. the PPO
    settings of `--controller ppo`, so that a run resumed under other settings is refused)."""
    d = config.run_config(seed)
    d.update(extra or {})
    d["body"] = None if frozen_body is None else np.asarray(frozen_body).astype(int).tolist()
    source_algorithm = experiment_algorithm(config.source) if config.source else DEFAULT_ALGORITHM
    if config.source:  # e.g. 'walker5-fixed': the controller whose champion bodies are frozen
        d["source_controller"] = experiment_controller(config.source)
    if config.algorithm != DEFAULT_ALGORITHM:  # analysis groups name the algorithm: 'fixed (map-elites)'
        d["group"] = f"{config.controller} ({config.algorithm})"
    if config.source_env or source_algorithm != DEFAULT_ALGORITHM:  # retraining: a group of its own
        src = d.get("source_controller") or "frozen"
        if source_algorithm != DEFAULT_ALGORITHM:
            src = f"{src} ({source_algorithm})"
        d["group"] = f"{config.controller} retrained on {src} bodies" + (
            f" from {config.source_env}" if config.source_env else "")
    d["n_params"] = int(spec.n_params)
    d["taichi_vox_version"] = _package_version()
    d["format"] = FORMAT_VERSION
    return d


class _Run:
    """One run: its RNG streams, strategy state, champion and history."""

    def __init__(self, config: EvolutionConfig, seed: int, run_dir, spec, frozen_body,
                 state: RunState | None = None):
        self.cfg, self.seed, self.dir, self.spec = config, int(seed), RunDir(run_dir), spec
        self.n_params = int(spec.n_params)
        self.extra = {"seed": self.seed, "experiment": config.experiment}
        self.np_rng = np.random.Generator(np.random.PCG64(self.seed))
        self.torch_gen = torch.Generator(device="cpu")
        self.torch_gen.manual_seed(self.seed)
        self.variation = Variation(config, spec, frozen_body, self.np_rng, self.torch_gen)
        self.strategy = get_strategy(config.algorithm)
        self.params = self.strategy.params(config, self.n_params)
        self.pending = None
        if state is None:
            self.generation = -1  # initial population not evaluated yet
            self.history: list[dict] = []
            self.evaluations, self.wall_time, self.next_id = 0, 0.0, 0
            self.champion = None
            self.state = self.strategy.init(self.params)
        else:
            self._restore(state)

    @classmethod
    def open(cls, config: EvolutionConfig, seed: int, run_dir, spec, frozen_body, extra=None) -> "_Run":
        """Check the directory, then build the run (fresh or from its checkpoint)."""
        run_config = run_config_of(config, seed, spec, frozen_body, extra)
        state = RunDir(run_dir).open_run(run_config)
        run = cls(config, seed, run_dir, spec, frozen_body, state)
        run.run_config = run_config
        return run

    # ---------------------------------------------------------------- what the strategy keeps

    @property
    def kept(self) -> Population:
        return self.strategy.kept(self.state)

    bodies = property(lambda self: self.kept.bodies)
    weights = property(lambda self: self.kept.weights)
    fitness = property(lambda self: self.kept.fitness)
    ages = property(lambda self: self.kept.ages)
    ids = property(lambda self: self.kept.ids)

    # ---------------------------------------------------------------- checkpoint

    def _restore(self, s: RunState) -> None:
        size, ck = self.cfg.size, self.dir.file(RunDir.CHECKPOINT)
        if s.bodies.shape[1:] != (size, size) or s.weights.shape[1:] != (self.n_params,):
            raise RunDirError(
                f"checkpoint in {ck} holds a population of shape {tuple(s.bodies.shape)} / weights "
                f"{tuple(s.weights.shape)}, expected (n, {size}, {size}) / (n, {self.n_params})"
            )
        kept = Population(s.bodies, s.weights, s.fitness, s.ages, s.ids)
        try:
            self.state = self.strategy.restore(self.params, kept, s.strategy_meta, s.strategy_arrays)
        except (KeyError, ValueError) as exc:
            raise RunDirError(f"checkpoint in {ck} does not fit algorithm {self.cfg.algorithm!r}: {exc}") from exc
        self.generation = s.generation
        self.next_id, self.evaluations, self.wall_time, self.champion = s.next_id, s.evaluations, s.wall_time, s.champion
        self.np_rng.bit_generator.state = s.np_state
        try:
            self.torch_gen.set_state(s.torch_state)
        except Exception as exc:
            raise RunDirError(f"corrupt checkpoint file {ck / 'torch_rng.pt'}: {exc}") from exc
        self.history = self.dir.read_history(s.generation).to_dict("records")

    def _run_state(self) -> RunState:
        kept = self.kept
        return RunState(
            generation=self.generation, bodies=kept.bodies, weights=kept.weights,
            fitness=kept.fitness, ages=kept.ages, ids=kept.ids, next_id=self.next_id,
            evaluations=self.evaluations, wall_time=self.wall_time,
            np_state=self.np_rng.bit_generator.state, torch_state=self.torch_gen.get_state(),
            champion=self.champion, strategy_meta=self.strategy.state_meta(self.state),
            strategy_arrays=self.strategy.state_arrays(self.state),
        )

    def save(self) -> None:
        """History, champion, then the checkpoint (resume truncates history to it)."""
        self.dir.write_history(self.history)
        self.dir.write_champion(self.champion, self.extra)
        self.dir.save_checkpoint(self._run_state())

    # ---------------------------------------------------------------- one generation

    def propose(self):
        """The strategy's new individuals, numbered: (bodies (n, s, s), weights (n, P), ages, ids)."""
        offspring = self.strategy.ask(self.params, self.state, self.generation + 1, self.variation)
        offspring.ids = np.arange(self.next_id, self.next_id + len(offspring), dtype=np.int64)
        self.next_id += len(offspring)
        self.pending = offspring
        return offspring.bodies, offspring.weights, offspring.ages, offspring.ids

    def accept(self, fitness: np.ndarray, seconds: float, weights: torch.Tensor | None = None) -> None:
        """Score the pending individuals (`weights`: the controllers evaluation ended with, if it
        changed them), update the champion, let the strategy keep what it keeps, log the row."""
        offspring, self.pending = self.pending, None
        offspring.fitness = np.asarray(fitness, dtype=np.float64)
        if weights is not None:
            offspring.weights = weights
        self.evaluations += len(offspring)
        self.wall_time += seconds
        top = int(best_order(offspring.fitness, offspring.ages, offspring.ids)[0])
        if self.champion is None or offspring.fitness[top] > self.champion.fitness:
            self.champion = Champion(offspring.bodies[top].copy(), offspring.weights[top].clone(),
                                     float(offspring.fitness[top]), self.generation + 1, int(offspring.ids[top]))
        self.state = self.strategy.tell(self.params, self.state, offspring, self.generation + 1, self.variation)
        self.generation += 1
        kept = self.kept
        best = int(best_order(kept.fitness, kept.ages, kept.ids)[0])
        self.history.append({
            "generation": self.generation,
            "best_fitness": float(kept.fitness[best]),
            "median_fitness": float(np.median(kept.fitness)),
            "best_age": int(kept.ages[best]),
            "best_id": int(kept.ids[best]),
            "evaluations": int(self.evaluations),
            "wall_time": float(self.wall_time),
            **population_diversity(kept.bodies, kept.fitness, kept.ages, kept.ids),
            **self.strategy.history_columns(self.params, self.state),
        })

    def result(self) -> RunResult:
        kept = self.kept
        return RunResult(
            seed=self.seed, run_dir=self.dir.path, generation=self.generation, champion=self.champion,
            history=history_frame(self.history), bodies=kept.bodies, weights=kept.weights,
            fitness=kept.fitness, ages=kept.ages, ids=kept.ids,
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


# ---------------------------------------------------------------- all runs in lockstep

def run_evolution(
    config: EvolutionConfig,
    run_dirs: Sequence,
    *,
    bodies: Sequence | None = None,
    evaluate: Callable | None = None,
    evaluate_generation: EvaluateGeneration | None = None,
    controller_spec=None,
    progress: Callable[[GenerationProgress], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    run_config_extra: dict | None = None,
) -> list[RunResult]:
    """Run (or resume) one run of `config.algorithm` per seed of `config`, all in lockstep, to
    `config.generations`.

    run_dirs: one directory per seed (see `default_run_dirs`); an existing directory of the same
    configuration is resumed from its checkpoint, one of another configuration is refused.
    bodies: mode 'retrain' only, one frozen body per seed.
    evaluate: called once per generation as evaluate(bodies, env=, controller=, steps=, arch=,
    precision=[, weights=(N, P) float64 tensor for learnable controllers]) and must return an
    object with `.fitness` (N,); default taichi_vox.evaluate.
    evaluate_generation: instead of `evaluate`, the whole evaluation step: called once per
    generation with a GenerationBatch, returns GenerationScores (fitness, and optionally the
    controllers it trained; see `simulator_evaluation`, the default).
    controller_spec: object with `.n_params` and `.init_weights(n, generator=, dtype=)`;
    default taichi_vox.controllers.get_controller(config.controller, grid_shape=(size, size)).
    progress: called after every generation with a GenerationProgress.
    should_stop: polled after every generation; when it returns True every run is checkpointed
    and the function returns early (rerunning resumes). The CLI sets it from Ctrl-C.
    run_config_extra: JSON-able entries added to every run's config.json (and compared on resume).
    Controller 'ppo' needs its evaluation step, spec and settings: `taichi_vox.learn.codesign`
    supplies all three (`run_codesign`).
    """
    config.validate()
    if evaluate is not None and evaluate_generation is not None:
        raise ValueError("give evaluate or evaluate_generation, not both")
    if config.controller == PPO_CONTROLLER and (evaluate_generation is None or controller_spec is None):
        raise ValueError("controller 'ppo' is trained by a PPO inner loop: run it through "
                         "taichi_vox.learn.codesign.run_codesign (tvox evolve --controller ppo)")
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
    step = evaluate_generation if evaluate_generation is not None else simulator_evaluation(evaluate)
    # check every directory before writing to any of them
    runs = [_Run.open(config, s, d, spec, b, run_config_extra) for s, d, b in zip(config.seeds, run_dirs, frozen)]
    for r in runs:
        r.dir.write_run_config(r.run_config)

    G = config.generations
    started = time.perf_counter()
    active = [r for r in runs if r.generation < G]
    while active:
        t0 = time.perf_counter()
        proposals = [r.propose() for r in active]
        slices, start = [], 0
        for p in proposals:
            slices.append(slice(start, start + len(p[3])))
            start += len(p[3])
        batch = GenerationBatch(
            config=config, bodies=[b for p in proposals for b in p[0]],
            weights=torch.cat([p[1] for p in proposals]),
            runs=tuple((r.seed, r.generation + 1, s) for r, s in zip(active, slices)))
        fitness, weights = _checked_scores(step(batch), batch)
        seconds = time.perf_counter() - t0
        for r, s in zip(active, slices):
            r.accept(fitness[s], seconds, weights[s] if weights is not batch.weights else None)
            if r.generation % config.checkpoint_every == 0 or r.generation == G:
                r.save()
        if progress is not None:
            best = tuple(float(r.history[-1]["best_fitness"]) for r in runs if r.history)
            progress(GenerationProgress(
                generation=min(r.generation for r in active), generations=G,
                best_fitness=max(best), best_fitness_per_run=best,
                generation_per_run=tuple(r.generation for r in runs),
                evaluations=len(batch.bodies),
                evaluations_per_second=len(batch.bodies) / max(seconds, 1e-12),
                elapsed=time.perf_counter() - started,
            ))
        active = [r for r in active if r.generation < G]
        if active and should_stop is not None and should_stop():
            for r in active:
                r.save()
            break
    return [r.result() for r in runs]


__all__ = ["run_evolution", "GenerationProgress", "RunResult", "GenerationBatch", "GenerationScores",
           "EvaluateGeneration", "simulator_evaluation", "resolve_controller", "run_config_of"]
