"""Typed configuration of an AFPO experiment (one or several seeds run in lockstep)."""
from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass
from pathlib import Path

from ..controllers.constants import CONTROLLER_NAMES
from ..envs import WORLD_NAMES
from .settings import MAX_SIZE, MIN_SIZE, experiment_name, setting_name

MODES = ("coopt", "retrain")
ARCHES = ("auto", "cpu", "cuda")
PRECISIONS = ("f64", "f32")

# Keys of a run's config.json that may change between a run and its resumption: they do not
# alter the trajectory (a longer `generations` extends a run; `checkpoint_every` only changes
# when state is saved) or they describe the software rather than the experiment.
RESUMABLE_KEYS = ("generations", "checkpoint_every", "taichi_vox_version")


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _plain(x):
    """numpy scalars -> Python numbers (so the config is JSON-able); other values unchanged."""
    if isinstance(x, numbers.Integral) and not isinstance(x, bool):
        return int(x)
    if isinstance(x, numbers.Real) and not isinstance(x, bool):
        return float(x)
    return x


@dataclass(frozen=True)
class EvolutionConfig:
    """Every parameter of an AFPO experiment; `seeds` lists the independent runs.

    mode 'coopt' co-optimises body and controller; 'retrain' freezes one given body per run
    and optimises a learnable controller only.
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
    steps: int = 500
    mutation_rate: float = 0.1  # per-cell body mutation probability
    weight_sigma: float = 0.1  # standard deviation of the controller mutation noise
    source: str = ""  # retrain: the experiment whose champion bodies are frozen, e.g. 'walker5-fixed'

    def __post_init__(self):
        seeds = (self.seeds,) if isinstance(self.seeds, numbers.Integral) else self.seeds
        object.__setattr__(self, "seeds", tuple(_plain(s) for s in seeds))
        for f in ("size", "generations", "population", "checkpoint_every", "steps",
                  "mutation_rate", "weight_sigma"):
            object.__setattr__(self, f, _plain(getattr(self, f)))
        self.validate()

    def validate(self) -> None:
        """Raise ValueError with a clear message for any bad parameter."""
        if self.env not in WORLD_NAMES:
            raise ValueError(f"unknown env {self.env!r}: expected one of {', '.join(WORLD_NAMES)}")
        if self.controller not in CONTROLLER_NAMES:
            raise ValueError(
                f"unknown controller {self.controller!r}: expected one of {', '.join(CONTROLLER_NAMES)}"
            )
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if self.mode == "retrain" and self.controller == "fixed":
            raise ValueError("mode 'retrain' optimises the controller only: it needs a learnable "
                             "controller ('modular' or 'global'), not 'fixed'")
        if not _is_int(self.size) or not MIN_SIZE <= self.size <= MAX_SIZE:
            raise ValueError(f"size must be an integer in {MIN_SIZE}..{MAX_SIZE}, got {self.size!r}")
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

    @property
    def setting(self) -> str:
        """The setting (world and size), e.g. 'W5' (see `settings`)."""
        return setting_name(self.env, self.size)

    @property
    def experiment(self) -> str:
        """The experiment's folder name, e.g. 'walker5-fixed' or 'bridge7-modular-retrain'."""
        return experiment_name(self.env, self.size, self.controller, self.mode)

    def run_config(self, seed: int) -> dict:
        """The JSON-able parameters of one run (`seed` replaces `seeds`)."""
        d = dataclasses.asdict(self)
        del d["seeds"]
        d["seed"] = int(seed)
        return d

    def replace(self, **changes) -> "EvolutionConfig":
        return dataclasses.replace(self, **changes)


def default_run_dirs(out, config: EvolutionConfig) -> list[Path]:
    """OUT/{experiment}/seed{k} for each seed, e.g. out/walker5-fixed/seed1."""
    return [Path(out) / config.experiment / f"seed{s}" for s in config.seeds]


__all__ = ["EvolutionConfig", "default_run_dirs", "MODES"]
