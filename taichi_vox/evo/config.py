"""Typed configuration of an experiment (one or several seeds run in lockstep, one search strategy)."""
from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..controllers.constants import EVOLVE_CONTROLLERS, PPO_CONTROLLER
from ..envs import EPISODE_STEPS, WORLD_NAMES
from ..envs.task_worlds import task_info, task_world
from ..envs.tasks.registry import (CUSTOM_TASK_SOURCES, TASK_IDS, custom_task_ids, get_task, is_custom_task,
                                   task_definition)
from ..kernels.devices import ARCHES
from .settings import (ALGORITHM_NAMES, DEFAULT_ALGORITHM, MAX_SIZE, MIN_SIZE, canonical_env, experiment_name, is_task,
                       named_like_task, setting_name, unknown_name)

MODES = ("coopt", "retrain")
PRECISIONS = ("f64", "f32")
PPO_PRESETS = ("tvox", "evogym")  # `learn.config.PRESETS` (evo does not import learn; a test checks they agree)
# Strategies that cannot use a controller trained from scratch for every new body, and why.
PPO_REFUSED = {"innovation-protection": "it protects a new body while its evolved controller re-adapts over "
                                         "generations, but with --controller ppo every new body's controller is "
                                         "trained from scratch, so there is nothing to protect: use ga, afpo or "
                                         "map-elites"}

# Keys of a run's config.json that may change between a run and its resumption: they do not
# alter the trajectory (a longer `generations` extends a run; `checkpoint_every` only changes
# when state is saved; every `arch` computes the same bits, see kernels/ieee_math.py) or they
# describe the software rather than the experiment.
RESUMABLE_KEYS = ("generations", "checkpoint_every", "taichi_vox_version", "arch", "env_module")
# Keys added to config.json after runs were written without them, with the value such a run had.
NEWER_KEY_DEFAULTS = {"algorithm": DEFAULT_ALGORITHM}


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _plain(x):
    """numpy scalars -> Python numbers (so the config is JSON-able); other values unchanged."""
    if isinstance(x, numbers.Integral) and not isinstance(x, bool):
        return int(x)
    if isinstance(x, numbers.Real) and not isinstance(x, bool):
        return float(x)
    return x


def default_steps(env: str) -> int:
    """The episode length a run of `env` uses unless told: a task's EvoGym limit (400 for
    Climber-v0), 500 for the paper's worlds."""
    return int(task_info(env).max_episode_steps) if is_task(env) else EPISODE_STEPS


def custom_task_record(env) -> dict:
    """What a run of a registered task adds to config.json to find it again: `env_module` (the
    --env-module that registered it, "" when Python code did) and `task` (its definition, which a
    resumed run must match); nothing for the built-in worlds and tasks."""
    if not is_custom_task(env):
        return {}
    return {"env_module": CUSTOM_TASK_SOURCES.get(env, ""), "task": task_definition(get_task(env))}


def unregistered_task(config: dict) -> str | None:
    """Why a run's task cannot be simulated here, or None: its config.json names a task id that
    no --env-module of this process registered (the message names the module it recorded)."""
    env = str(config.get("env", config.get("task_id", "")))
    if is_task(env) or not named_like_task(env):
        return None
    module = config.get("env_module")
    where = f"--env-module {module}" if module else "--env-module with the file that registers it"
    return f"{env} is a task of your own that this process has not registered: give {where}"


def evolvable_task_ids() -> tuple[str, ...]:
    """The built-in task ids a run can use: those `evaluate` scores in the kernel, in registry
    order (a registered task is scored too: `envs.tasks.registry.custom_task_ids`)."""
    from ..kernels.rewards import NOT_FUSED

    return tuple(t for t in TASK_IDS if t not in NOT_FUSED)


def check_env(env) -> None:
    """ValueError (one line) unless `env` is a paper short name or a task `evaluate` scores."""
    if env in WORLD_NAMES:
        return
    if not is_task(env):
        from ..kernels.rewards import NOT_FUSED

        raise ValueError(unknown_name("env", env, (*WORLD_NAMES, *evolvable_task_ids(), *custom_task_ids()))
                         + f"; not scored in the kernel: {', '.join(t for t in TASK_IDS if t in NOT_FUSED)}")
    from ..evaluation import scoring_task

    scoring_task(env)  # raises for a task the kernel cannot score, naming it and why


@lru_cache(maxsize=None)
def _placement_problem(task_id: str, size: int) -> str | None:
    """Why a size x size body cannot stand at the task's robot cell (it overlaps the world), or None."""
    try:
        task_world(task_id, body=np.ones((size, size), dtype=np.int64))
    except ValueError as exc:
        return str(exc)
    return None


def fitting_sizes(env: str) -> list[int]:
    """Body sizes in MIN_SIZE..MAX_SIZE whose full bounding box fits where `env` places robots."""
    if not is_task(env):
        return list(range(MIN_SIZE, MAX_SIZE + 1))
    return [s for s in range(MIN_SIZE, MAX_SIZE + 1) if _placement_problem(env, s) is None]


def check_size_fits(env: str, size: int) -> None:
    """ValueError (one line) when a size x size bounding box at the task's robot cell overlaps
    the task's world (terrain or objects): evolution may fill any cell of it."""
    if not is_task(env):
        return
    problem = _placement_problem(env, size)
    if problem is None:
        return
    fits = fitting_sizes(env)
    sizes = f"{fits[0]}..{fits[-1]}" if fits and fits == list(range(fits[0], fits[-1] + 1)) else \
        (", ".join(map(str, fits)) or "none")
    raise ValueError(f"size {size} does not fit {env}: a {size}x{size} body at the task's robot cell "
                     f"{tuple(task_info(env).robot_origin)} overlaps its world ({problem}); sizes that fit: {sizes}")


@dataclass(frozen=True)
class EvolutionConfig:
    """Every parameter of an experiment; `seeds` lists the independent runs, `algorithm` the
    search strategy (default AFPO, the paper's).

    mode 'coopt' co-optimises body and controller; 'retrain' freezes one given body per run
    and optimises a learnable controller only.

    env: the paper's 'walker' or 'bridge' (fitness: the paper's R) or any EvoGym task id that
    `taichi_vox.evaluate` scores (fitness: the task's episode return; Walker-v0 and
    BridgeWalker-v0 are scored as `evaluate` scores them, see there). steps: by default the
    task's EvoGym episode limit, 500 for the paper's worlds.
    """

    env: str
    size: int
    controller: str
    generations: int
    seeds: tuple[int, ...] = (1,)
    population: int = 16
    checkpoint_every: int = 50
    arch: str = "cpu"
    precision: str = "f64"
    mode: str = "coopt"
    steps: int | None = None  # None: default_steps(env)
    mutation_rate: float = 0.1  # per-cell body mutation probability
    weight_sigma: float = 0.1  # standard deviation of the controller mutation noise
    source: str = ""  # retrain: the experiment whose champion bodies are frozen, e.g. 'walker5-fixed'
    source_env: str = ""  # transfer retrain: the env the frozen bodies were evolved in, when not `env`
    algorithm: str = DEFAULT_ALGORITHM  # the search strategy (`evo.strategies`): afpo, map-elites, ...
    # controller 'ppo' only (`learn.codesign`): PPO timesteps per new body (None: the preset's) and the preset
    ppo_timesteps: int | None = None
    ppo_preset: str = "tvox"

    def __post_init__(self):
        seeds = (self.seeds,) if isinstance(self.seeds, numbers.Integral) else self.seeds
        if isinstance(self.env, str):  # one name per world and scoring rule ('Walker-v0' -> 'walker')
            object.__setattr__(self, "env", canonical_env(self.env, self.controller))
        if self.source_env:
            source_env = canonical_env(self.source_env, self.controller)
            object.__setattr__(self, "source_env", "" if source_env == self.env else source_env)
        object.__setattr__(self, "seeds", tuple(_plain(s) for s in seeds))
        if self.steps is None and isinstance(self.env, str) and (self.env in WORLD_NAMES or is_task(self.env)):
            object.__setattr__(self, "steps", default_steps(self.env))
        for f in ("size", "generations", "population", "checkpoint_every", "steps",
                  "mutation_rate", "weight_sigma", "ppo_timesteps"):
            object.__setattr__(self, f, _plain(getattr(self, f)))
        self.validate()

    def validate(self) -> None:
        """Raise ValueError with a clear message for any bad parameter."""
        check_env(self.env)
        if self.controller not in EVOLVE_CONTROLLERS:
            raise ValueError(
                f"unknown controller {self.controller!r}: expected one of {', '.join(EVOLVE_CONTROLLERS)}"
            )
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if self.mode == "retrain" and self.controller == "fixed":
            raise ValueError("mode 'retrain' optimises the controller only: it needs a learnable "
                             "controller ('modular' or 'global'), not 'fixed'")
        if not _is_int(self.size) or not MIN_SIZE <= self.size <= MAX_SIZE:
            raise ValueError(f"size must be an integer in {MIN_SIZE}..{MAX_SIZE}, got {self.size!r}")
        check_size_fits(self.env, self.size)
        if not _is_int(self.generations) or self.generations < 1:
            raise ValueError(f"generations must be an integer >= 1, got {self.generations!r}")
        if not _is_int(self.population) or self.population < 1:
            raise ValueError(f"population must be an integer >= 1, got {self.population!r}")
        if not _is_int(self.checkpoint_every) or self.checkpoint_every < 1:
            raise ValueError(f"checkpoint_every must be an integer >= 1, got {self.checkpoint_every!r}")
        if not _is_int(self.steps) or self.steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got {self.steps!r}")
        if self.arch not in ARCHES:
            raise ValueError(f"unknown arch {self.arch!r}: expected one of {', '.join(ARCHES)}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"unknown precision {self.precision!r}: expected 'f64' or 'f32'")
        if self.source_env and self.mode != "retrain":
            raise ValueError("source_env (the env champion bodies come from) applies only to mode 'retrain'")
        if self.algorithm not in ALGORITHM_NAMES:
            raise ValueError(f"unknown algorithm {self.algorithm!r}: expected one of {', '.join(ALGORITHM_NAMES)}")
        if self.mode == "retrain" and self.algorithm != DEFAULT_ALGORITHM:
            raise ValueError(f"mode 'retrain' evolves controllers on frozen bodies with {DEFAULT_ALGORITHM}; "
                             f"algorithm {self.algorithm!r} needs bodies to evolve (mode 'coopt')")
        if self.algorithm == "ga" and self.population < 3:
            raise ValueError(f"algorithm 'ga' keeps at least 2 survivors and makes children: population must be "
                             f">= 3, got {self.population}")
        if not self.seeds:
            raise ValueError("seeds must list at least one seed")
        for s in self.seeds:
            if not _is_int(s) or s < 0:
                raise ValueError(f"seeds must be non-negative integers, got {s!r}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct, got {list(self.seeds)}")
        if not (0.0 < float(self.mutation_rate) <= 1.0):
            raise ValueError(f"mutation_rate must be in (0, 1], got {self.mutation_rate!r}")
        if not float(self.weight_sigma) >= 0.0:
            raise ValueError(f"weight_sigma must be >= 0, got {self.weight_sigma!r}")
        self._validate_ppo()

    def _validate_ppo(self) -> None:
        """Controller 'ppo' (a PPO inner loop, `learn.codesign`): an EvoGym task, co-optimisation,
        a strategy that can use it, positive timesteps; the ppo_* fields belong to it alone."""
        if self.controller != PPO_CONTROLLER:
            if self.ppo_timesteps is not None:
                raise ValueError(f"ppo-timesteps applies only to controller 'ppo', not {self.controller!r}")
            if self.ppo_preset != "tvox":
                raise ValueError(f"ppo-preset applies only to controller 'ppo', not {self.controller!r}")
            return
        if self.env in WORLD_NAMES:
            raise ValueError(f"controller 'ppo' trains on an EvoGym task's reward and is scored by its eval return: "
                             f"give a task id such as Walker-v0, not the paper's world {self.env!r}")
        if self.mode != "coopt":
            raise ValueError("controller 'ppo' trains every body's controller from scratch: mode 'retrain' "
                             "(evolving controllers on frozen bodies) does not apply; use tvox ppo for fixed bodies")
        if self.algorithm in PPO_REFUSED:
            raise ValueError(f"algorithm {self.algorithm!r} cannot use controller 'ppo': {PPO_REFUSED[self.algorithm]}")
        if self.ppo_timesteps is not None and (not _is_int(self.ppo_timesteps) or self.ppo_timesteps < 1):
            raise ValueError(f"ppo-timesteps must be a positive integer, got {self.ppo_timesteps!r}")
        if self.ppo_preset not in PPO_PRESETS:
            raise ValueError(f"unknown ppo-preset {self.ppo_preset!r}: expected one of {', '.join(PPO_PRESETS)}")

    @property
    def setting(self) -> str:
        """The setting (world and size), e.g. 'W5' or 'Climber-v0:5' (see `settings`)."""
        return setting_name(self.env, self.size)

    @property
    def experiment(self) -> str:
        """The experiment's folder name, e.g. 'walker5-fixed', 'bridge7-modular-retrain' or
        'Climber-v0-5-fixed'; another algorithm than AFPO is appended: 'walker5-fixed-map-elites'."""
        return experiment_name(self.env, self.size, self.controller, self.mode, self.algorithm)

    def run_config(self, seed: int) -> dict:
        """The JSON-able parameters of one run (`seed` replaces `seeds`)."""
        d = dataclasses.asdict(self)
        del d["seeds"]
        if not d["source_env"]:  # only transfer runs record it: other runs' config.json are as before
            del d["source_env"]
        if self.controller != PPO_CONTROLLER:  # only PPO runs record these: other runs' config.json are as before
            del d["ppo_timesteps"], d["ppo_preset"]
        d.update(custom_task_record(self.env))
        d["seed"] = int(seed)
        return d

    def replace(self, **changes) -> "EvolutionConfig":
        return dataclasses.replace(self, **changes)


def default_run_dirs(out, config: EvolutionConfig) -> list[Path]:
    """OUT/{experiment}/seed{k} for each seed, e.g. out/walker5-fixed/seed1."""
    return [Path(out) / config.experiment / f"seed{s}" for s in config.seeds]


__all__ = ["EvolutionConfig", "default_run_dirs", "MODES", "NEWER_KEY_DEFAULTS", "default_steps", "check_env", "check_size_fits",
           "fitting_sizes", "evolvable_task_ids"]
