"""Names of settings and experiments, built and parsed in this one place.

A *setting* is a world and a body size. The paper's worlds are named by the world's letter and
the size: 'W5' is walker (Walker-v0 with the paper's goal line) with 5x5 bodies, 'B7' bridge
with 7x7 (the paper's names; the analysis labels, `tvox grid --settings` and the tables all use
them). Any EvoGym task is named by its task id, a colon and the size: 'Climber-v0:5'. The two
forms cannot clash: a task id always holds '-v' and the colon, a paper name never does.

An *experiment* is a setting evolved with one controller; its name is the folder its seeds'
run directories live in: 'walker5-fixed', 'walker5-modular'; retraining the champion bodies of
one with a fresh controller is 'walker5-fixed-retrain-modular'. Run-directory format 1 stores
experiment names (config.json's `source`, grid.json's task keys), so they keep this spelling.
A task's experiments are '<task id>-<size>-<controller>': 'Climber-v0-5-fixed',
'Climber-v0-5-fixed-retrain-modular'.

Scoring (one rule, stated here and in the CLI help): the paper's two worlds are one setting
whatever they are called: 'walker' and 'Walker-v0' (and 'bridge' and 'BridgeWalker-v0') are the
same world, scored by the paper's R and named 'W5' / 'walker5-fixed' (`canonical_env`). Every
other EvoGym task is scored by its episode return. Controller 'ppo' (a PPO policy trained on the
task's reward) is scored by its evaluation return on every task, so its runs of the paper's
worlds carry the task id: 'Walker-v0-5-ppo', setting 'Walker-v0:5'.

World names come from `taichi_vox.envs.WORLD_NAMES`, task ids from
`taichi_vox.envs.tasks.registry.task_ids()` (the built-in ones, then those registered with
`taichi_vox.register_task`, which share their form: a name, '-v' and a version) and controller names from
`taichi_vox.controllers.constants.EVOLVE_CONTROLLERS` (CONTROLLER_NAMES and 'ppo'); nothing here lists them again.
"""
from __future__ import annotations

import difflib
import re

from ..controllers.constants import EVOLVE_CONTROLLERS, PPO_CONTROLLER
from ..envs import WORLD_NAMES
from ..envs.tasks.registry import PAPER_WORLDS, has_task, task_ids

MIN_SIZE, MAX_SIZE = 3, 10
# Search strategies (`evo.strategies` implements one module per name). AFPO's experiments keep
# their names ('walker5-fixed'); another algorithm's carry it as a suffix: 'walker5-fixed-map-elites'.
ALGORITHM_NAMES = ("afpo", "innovation-protection", "map-elites", "ga")
DEFAULT_ALGORITHM = "afpo"
ENV_LETTERS = {name: name[0].upper() for name in WORLD_NAMES}  # walker -> W, bridge -> B
LETTER_ENVS = {letter: name for name, letter in ENV_LETTERS.items()}
if len(LETTER_ENVS) != len(ENV_LETTERS):  # pragma: no cover - guards a new world's name
    raise ImportError(f"two worlds share a setting letter: {ENV_LETTERS}")


TASK_ID_FORM = re.compile(r"[A-Za-z][A-Za-z0-9_]*-v[0-9]+")  # every task id's form (`register_task` checks it)
PAPER_TASK_WORLDS = {task: name for name, task in PAPER_WORLDS.items()}  # Walker-v0 -> walker


def canonical_env(env, controller: str | None = None) -> str:
    """The one name of a world under its scoring rule (module docstring): 'Walker-v0' ->
    'walker' (the paper's R), except for controller 'ppo' (scored by the task's return), for
    which 'walker' -> 'Walker-v0'. Any other name is returned as given."""
    env = str(env)
    if controller == PPO_CONTROLLER:
        return PAPER_WORLDS.get(env, env)
    return PAPER_TASK_WORLDS.get(env, env)


def closest_names(name, valid, n: int = 3) -> list[str]:
    """Up to `n` names of `valid` closest to `name` (case ignored), best first."""
    by_lower = {}
    for v in valid:
        by_lower.setdefault(str(v).lower(), str(v))
    near = difflib.get_close_matches(str(name).strip().lower(), list(by_lower), n=n, cutoff=0.6)
    return [by_lower[k] for k in near]


def unknown_name(kind: str, name, valid) -> str:
    """The one-line answer to an unknown name: the closest matches first, then every valid name."""
    near = closest_names(name, valid)
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    return f"unknown {kind} {str(name)!r}{hint} (valid: {', '.join(map(str, valid))})"


def is_task(env) -> bool:
    """True for an EvoGym task id ('Climber-v0') or a registered one (`register_task`), False
    for the paper's short names."""
    return has_task(str(env))


def named_like_task(env) -> bool:
    """True for a task id, registered in this process or not: a run of a task registered by an
    --env-module keeps its task's names where the module was not imported (figures, view)."""
    return is_task(env) or TASK_ID_FORM.fullmatch(str(env)) is not None


def setting_name(env: str, size) -> str:
    """'walker', 5 -> 'W5'; 'Climber-v0', 5 -> 'Climber-v0:5'. A world in neither list (a run
    from a newer version) gets its capitalised first letter."""
    if named_like_task(env):
        return f"{env}:{int(size)}"
    letter = ENV_LETTERS.get(str(env), str(env)[:1].upper() or "?")
    return f"{letter}{int(size)}"


def _task_id(text: str) -> str | None:
    """The task id spelt `text`, ignoring case ('climber-v0' -> 'Climber-v0'), or None."""
    by_lower = {t.lower(): t for t in task_ids()}
    return by_lower.get(text.strip().lower())


def _check_size(name: str, size: int) -> int:
    if not MIN_SIZE <= size <= MAX_SIZE:
        raise ValueError(f"setting {name!r}: size must be in {MIN_SIZE}..{MAX_SIZE}")
    return size


def parse_setting(name: str) -> tuple[str, int]:
    """'W5' -> ('walker', 5); 'b7' -> ('bridge', 7); 'Climber-v0:5' -> ('Climber-v0', 5).
    ValueError for anything else (an unknown task's message lists the valid ids)."""
    raw = str(name).strip()
    if ":" in raw:
        task, _, digits = raw.rpartition(":")
        task_id = _task_id(task)
        if task_id is None:
            own = ("; a task of your own needs --env-module with the file that registers it"
                   if TASK_ID_FORM.fullmatch(task.strip()) else "")
            raise ValueError(f"setting {raw!r}: " + unknown_name("task", task.strip(), task_ids()) + own)
        if not digits.strip().isdigit():
            raise ValueError(f"setting {raw!r} is not like '{task_id}:5' (task id, a colon, then the size)")
        return task_id, _check_size(raw, int(digits))
    if _task_id(raw) is not None:  # a task id without its size
        raise ValueError(f"setting {raw!r} lacks the body size: give it as '{_task_id(raw)}:5' "
                         f"(task id, a colon, then a size in {MIN_SIZE}..{MAX_SIZE})")
    name = raw.upper()
    if len(name) < 2 or name[0] not in LETTER_ENVS or not name[1:].isdigit():
        examples = ", ".join(f"{letter}5" for letter in LETTER_ENVS)
        worlds = ", ".join(f"{letter} = {env}" for letter, env in LETTER_ENVS.items())
        near = closest_names(raw.partition(":")[0], task_ids())
        hint = f" (did you mean {near[0]}:5?)" if near else ""
        raise ValueError(f"setting {raw!r} is not like {examples} ({worlds}, then a size in {MIN_SIZE}..{MAX_SIZE}) "
                         f"or a task id, a colon and the size such as Climber-v0:5{hint}")
    return LETTER_ENVS[name[0]], _check_size(raw, int(name[1:]))


def normalise_setting(name: str) -> str:
    """The canonical spelling of a setting: 'w5' -> 'W5', 'climber-v0:5' -> 'Climber-v0:5', and
    the paper's worlds by their task ids, scored by the paper's R as they are: 'Walker-v0:5' ->
    'W5' (`canonical_env`)."""
    env, size = parse_setting(name)
    return setting_name(canonical_env(env), size)


def is_paper_setting(name: str) -> bool:
    """True for the paper's settings ('W5', 'B7'), False for a task setting ('Climber-v0:5').
    ValueError for a name that is neither."""
    return not is_task(parse_setting(name)[0])


def setting_label(name: str) -> str:
    """A readable title of a setting from the task registry: 'W5' -> 'W5 (Walker-v0, 5×5)',
    'Climber-v0:5' -> 'Climber-v0, 5×5'. A name that does not parse is returned unchanged."""
    from ..envs.worlds import PAPER_WORLDS

    try:
        env, size = parse_setting(name)
    except ValueError:
        return str(name)
    if is_task(env):
        return f"{env}, {size}×{size}"
    task_id = PAPER_WORLDS[env][0] if env in PAPER_WORLDS else env
    return f"{setting_name(env, size)} ({task_id}, {size}×{size})"


def setting_order_key(name: str) -> tuple:
    """Sort key: the paper's worlds in WORLD_NAMES order, each by size (W5, W7, B5, B7), then
    tasks in registry order, each by size, then names that do not parse."""
    try:
        env, size = parse_setting(name)
    except ValueError:
        return (2, 0, 0, str(name))
    if is_task(env):
        return (1, task_ids().index(env), size, "")
    if named_like_task(env):  # a registered task this process does not know: after the known ones
        return (1, len(task_ids()), size, str(env))
    worlds = list(WORLD_NAMES)
    return (0, worlds.index(env) if env in worlds else len(worlds), size, "")


def experiment_name(env: str, size: int, controller: str, mode: str = "coopt",
                    algorithm: str = DEFAULT_ALGORITHM) -> str:
    """'walker', 5, 'fixed' -> 'walker5-fixed'; 'Climber-v0', 5, 'fixed' -> 'Climber-v0-5-fixed';
    mode 'retrain' appends '-retrain'; an algorithm other than AFPO appends its name:
    'walker5-fixed-map-elites'."""
    name = f"{env}-{int(size)}-{controller}" if named_like_task(env) else f"{env}{int(size)}-{controller}"
    if algorithm != DEFAULT_ALGORITHM:
        name = f"{name}-{algorithm}"
    return name + "-retrain" if mode == "retrain" else name


def experiment_algorithm(name: str) -> str:
    """The algorithm of a co-optimisation experiment name: 'walker5-fixed-map-elites' ->
    'map-elites', 'walker5-fixed' -> 'afpo'."""
    for algorithm in ALGORITHM_NAMES:
        if algorithm != DEFAULT_ALGORITHM and str(name).endswith(f"-{algorithm}"):
            return algorithm
    return DEFAULT_ALGORITHM


def retrain_experiment_name(source: str, controller: str, target: str | None = None) -> str:
    """Where fresh `controller`s evolved on the champion bodies of experiment `source` go:
    'walker5-fixed', 'modular' -> 'walker5-fixed-retrain-modular'. Retraining them in another
    world `target` (transfer) appends it: 'Climber-v0-5-fixed-retrain-modular-on-Carrier-v0'."""
    name = f"{source}-retrain-{controller}"
    return f"{name}-on-{target}" if target else name


def experiment_controller(name: str) -> str | None:
    """The controller of a co-optimisation experiment name ('walker5-fixed' -> 'fixed',
    'walker5-fixed-map-elites' -> 'fixed'), or None."""
    name = str(name)
    algorithm = experiment_algorithm(name)
    if algorithm != DEFAULT_ALGORITHM:
        name = name[:-len(algorithm) - 1]
    last = name.rsplit("-", 1)[-1]
    return last if last in EVOLVE_CONTROLLERS else None


__all__ = ["canonical_env", "closest_names", "unknown_name", "PAPER_TASK_WORLDS", "MIN_SIZE", "MAX_SIZE", "ENV_LETTERS", "is_task", "setting_name", "parse_setting",
           "normalise_setting", "is_paper_setting", "setting_label", "setting_order_key", "experiment_name",
           "retrain_experiment_name", "experiment_controller", "experiment_algorithm", "ALGORITHM_NAMES",
           "DEFAULT_ALGORITHM"]
