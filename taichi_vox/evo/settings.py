"""Names of settings and experiments, built and parsed in this one place.

A *setting* is a world and a body size, named by the world's letter and the size: 'W5' is
Walker-v0 with 5x5 bodies, 'B7' BridgeWalker-v0 with 7x7 (the paper's names; the analysis
labels, `tvox grid --settings` and the tables all use them).

An *experiment* is a setting evolved with one controller; its name is the folder its seeds'
run directories live in: 'walker5-fixed', 'walker5-modular'; retraining the champion bodies of
one with a fresh controller is 'walker5-fixed-retrain-modular'. Run-directory format 1 stores
experiment names (config.json's `source`, grid.json's task keys), so they keep this spelling.

World names come from `taichi_vox.envs.WORLD_NAMES` and controller names from
`taichi_vox.controllers.CONTROLLER_NAMES`; nothing here lists them again.
"""
from __future__ import annotations

from ..controllers.constants import CONTROLLER_NAMES
from ..envs import WORLD_NAMES

MIN_SIZE, MAX_SIZE = 3, 10
ENV_LETTERS = {name: name[0].upper() for name in WORLD_NAMES}  # walker -> W, bridge -> B
LETTER_ENVS = {letter: name for name, letter in ENV_LETTERS.items()}
if len(LETTER_ENVS) != len(ENV_LETTERS):  # pragma: no cover - guards a new world's name
    raise ImportError(f"two worlds share a setting letter: {ENV_LETTERS}")


def setting_name(env: str, size) -> str:
    """'walker', 5 -> 'W5'. A world not in WORLD_NAMES (a run from a newer version) gets its
    capitalised first letter."""
    letter = ENV_LETTERS.get(str(env), str(env)[:1].upper() or "?")
    return f"{letter}{int(size)}"


def parse_setting(name: str) -> tuple[str, int]:
    """'W5' -> ('walker', 5); 'b7' -> ('bridge', 7). ValueError for anything else."""
    name = name.strip().upper()
    if len(name) < 2 or name[0] not in LETTER_ENVS or not name[1:].isdigit():
        examples = ", ".join(f"{letter}5" for letter in LETTER_ENVS)
        worlds = ", ".join(f"{letter} = {env}" for letter, env in LETTER_ENVS.items())
        raise ValueError(f"setting {name!r} is not like {examples} ({worlds}, then the size)")
    size = int(name[1:])
    if not MIN_SIZE <= size <= MAX_SIZE:
        raise ValueError(f"setting {name!r}: size must be in {MIN_SIZE}..{MAX_SIZE}")
    return LETTER_ENVS[name[0]], size


def experiment_name(env: str, size: int, controller: str, mode: str = "coopt") -> str:
    """'walker', 5, 'fixed' -> 'walker5-fixed'; mode 'retrain' appends '-retrain'."""
    name = f"{env}{int(size)}-{controller}"
    return name + "-retrain" if mode == "retrain" else name


def retrain_experiment_name(source: str, controller: str) -> str:
    """Where fresh `controller`s evolved on the champion bodies of experiment `source` go:
    'walker5-fixed', 'modular' -> 'walker5-fixed-retrain-modular'."""
    return f"{source}-retrain-{controller}"


def experiment_controller(name: str) -> str | None:
    """The controller of a co-optimisation experiment name ('walker5-fixed' -> 'fixed'), or None."""
    last = str(name).rsplit("-", 1)[-1]
    return last if last in CONTROLLER_NAMES else None


__all__ = ["MIN_SIZE", "MAX_SIZE", "ENV_LETTERS", "setting_name", "parse_setting", "experiment_name",
           "retrain_experiment_name", "experiment_controller"]
