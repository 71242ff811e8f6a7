"""`register_task`: a custom task built from the kernel's catalogue, run at kernel speed.

A task is data (`envs.tasks.base.Task`): its world (a world file or an `EvoWorld` without a
robot), the robot's cell, its episode limit, its observation parts (`OBSERVATION_PARTS`: an
object's COM velocity, orientation, COM offset from the robot; the robot's points relative to
its COM; floor and ceiling sight), its reward and its termination and bonus thresholds
(`TERMINATION_TERMS`, e.g. goal_x and goal_bonus). The kernel computes all of it per step, as
for the 32 built-in tasks; `register_task` checks every name (one line naming the unknown one
and the catalogue), registers gymnasium ids ``taichi_vox/<id>`` (make and make_vec, the
built-in tasks' entry points) and makes the id known to the rest of the package
(`envs.tasks.registry.CUSTOM_TASKS`: evaluate by id, evolve, ppo, view); the returned `Task` is
what `evaluate(bodies, env=task)` and `VoxelVectorEnv(task, ...)` take.

The reward is one term (`REWARD_TERMS`: the kernel's reward kinds, e.g. "dx" for the COM x
gained per step), which runs the built-in tasks' kernel unchanged, or a weighted sum
``{term: weight}`` of catalogue terms and Taichi functions (``@ti.func``, see
`kernels.rewards.build_rewards` for what a term receives and returns), which compiles a kernel
variant of its own (`kernels.episode.episode_kernels`, cached per process and on disk). A
Taichi term is compiled alone at registration (`kernels.rewards.check_custom_term`), so a
broken one is refused in one line naming it. `load_env_module` imports a file that calls
`register_task`: the CLI's ``--env-module``, recorded in a run's config.json.

Units are the built-in tasks' (EvoGym's BenchmarkBase: simulation units, 0.1 per voxel), so a
task written for `EvoGymBase` in voxels (EvoGym's tutorial) has its observation and Δx reward
scaled by 0.1 here; the unstable penalty (-3, terminate) is the kernel's for every task.
"""
from __future__ import annotations

import hashlib
import inspect
import math
import numbers
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..envs.constants import ROBOT_NAME
from ..envs.evo_world import EvoWorld
from ..envs.tasks.base import ObsPart, RewardRule, RewardTerm, Task, TaskWorld
from ..envs.tasks.registry import CUSTOM_TASK_SOURCES, TASK_IDS, add_custom_task, has_task
from ..envs.world_file import WorldSpec, load_world_file
from ..evo.settings import TASK_ID_FORM
from ..gym import NAMESPACE
from ..kernels.layout import OBS, TASK_PARAMS
from ..kernels.rewards import SUMMABLE_KINDS, check_custom_term, compile_rule

OBSERVATION_PARTS = tuple(k for k in OBS.names if k not in ("goal_index", "goal_x"))  # (BidirectionalWalker's own)
REWARD_TERMS = SUMMABLE_KINDS
TERMINATION_TERMS = tuple(p[len("task_"):] for p in TASK_PARAMS)
SENSOR_PARTS = ("floor", "ceil")


def _world_spec(task_id: str, world) -> WorldSpec:
    if isinstance(world, EvoWorld):
        spec = WorldSpec(task_id, world.to_specs(), (world.grid_size.x, world.grid_size.y))
    elif isinstance(world, (str, Path)):
        spec = load_world_file(world)
        spec.name = task_id
    else:
        raise TypeError(f"{task_id}: world must be an EvoWorld or a world file path, got {type(world).__name__}")
    robots = [o.name for o in spec.objects if o.is_robot]
    if robots:
        raise ValueError(f"{task_id}: the world holds robot(s) {robots}; the body is given per env (make(..., body=))")
    return spec


def _observation(task_id: str, observation, names: tuple[str, ...]) -> tuple[ObsPart, ...]:
    parts = []
    for k, part in enumerate(observation):
        if isinstance(part, str):
            part = ObsPart(part)
        if not isinstance(part, ObsPart):
            raise TypeError(f"{task_id}: observation[{k}] must be a part name or an ObsPart, got {part!r}")
        if part.kind not in OBSERVATION_PARTS:
            raise ValueError(f"{task_id}: unknown observation part {part.kind!r}; the catalogue: "
                             f"{', '.join(OBSERVATION_PARTS)}")
        if part.kind in SENSOR_PARTS and (not part.terrain or part.sight_dist < 1):
            raise ValueError(f"{task_id}: observation part {part.kind!r} needs terrain objects and sight_dist >= 1: "
                             f"ObsPart({part.kind!r}, terrain=('ground',), sight_dist=5)")
        for name in (part.object, *part.terrain):
            if name != ROBOT_NAME and name not in names:
                raise ValueError(f"{task_id}: observation part {part.kind!r} reads object {name!r}, which the world "
                                 f"does not have (objects: {', '.join(names)})")
        parts.append(part)
    if not parts:
        raise ValueError(f"{task_id}: the observation needs at least one part ({', '.join(OBSERVATION_PARTS)})")
    return tuple(parts)


def _term_name(term) -> str:
    return str(getattr(term, "__name__", repr(term)))


def _custom_term(task_id: str, term, weight: float) -> RewardTerm:
    """A Taichi function as a reward term: a ``@ti.func`` of four read-back structs, compiled
    alone once here (`kernels.rewards.check_custom_term`) so that a broken term is refused now."""
    name = _term_name(term)
    if not getattr(term, "_is_taichi_function", False):
        raise ValueError(f"{task_id}: reward term {name!r} is a Python function, not a Taichi function: decorate "
                         f"it with @ti.func (it runs inside the kernel)")
    try:
        params = list(inspect.signature(term).parameters.values())  # (ti.func keeps __wrapped__)
    except (AttributeError, TypeError, ValueError):
        params = None
    if params is not None and (len(params) != 4 or any(p.kind not in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
                                                       for p in params)):
        raise ValueError(f"{task_id}: reward term {name!r} takes ({', '.join(p.name for p in params)}); a term "
                         f"takes (robot_start, robot_end, object_start, object_end)")
    check_custom_term(task_id, name, term)
    return RewardTerm(name, weight, term)


def _weight(task_id: str, name: str, weight) -> float:
    if isinstance(weight, bool) or not isinstance(weight, numbers.Real) or not math.isfinite(float(weight)) \
            or float(weight) == 0.0:
        raise ValueError(f"{task_id}: reward term {name!r} has weight {weight!r}; a weight is a finite non-zero "
                         f"number")
    return float(weight)


def _reward(task_id: str, reward) -> tuple[str, tuple[RewardTerm, ...]]:
    """(kind, terms): one catalogue term of weight 1 keeps its kind (the built-in tasks' code
    path, bit for bit); anything else is kind "weighted" with its terms in the given order."""
    if isinstance(reward, str) or callable(reward):
        reward = {reward: 1.0}
    if not isinstance(reward, Mapping) or not reward:
        raise ValueError(f"{task_id}: reward must be a term name, a Taichi function or a mapping {{term: weight}}, "
                         f"got {reward!r}")
    terms, names = [], set()
    for term, weight in reward.items():
        name = term if isinstance(term, str) else _term_name(term)
        w = _weight(task_id, name, weight)
        if isinstance(term, str):
            if term not in REWARD_TERMS:
                raise ValueError(f"{task_id}: unknown reward term {term!r}; the catalogue: {', '.join(REWARD_TERMS)}"
                                 f" (or a @ti.func)")
            terms.append(RewardTerm(term, w))
        elif callable(term):
            terms.append(_custom_term(task_id, term, w))
        else:
            raise ValueError(f"{task_id}: reward term {term!r} must be a catalogue name ({', '.join(REWARD_TERMS)}) "
                             f"or a @ti.func")
        if name in names:
            raise ValueError(f"{task_id}: two reward terms are named {name!r}; give each Taichi function its own name")
        names.add(name)
    if len(terms) == 1 and terms[0].func is None and terms[0].weight == 1.0:
        return terms[0].name, ()
    return "weighted", tuple(terms)


def register_task(task_id: str, world, robot_origin: tuple[int, int], observation: Sequence,
                  reward, terminations: Mapping[str, float] | None = None, max_episode_steps: int = 1000,
                  task_object: str | None = None, description: str = "") -> Task:
    """Define a task from the kernel's catalogue and register ``taichi_vox/<task_id>`` with gymnasium.

    `world`: an `EvoWorld` (without the robot) or a world file; `robot_origin`: the world cell
    of the body's bottom-left cell; `observation`: part names or `ObsPart`s, in order;
    `reward`: a term name, or ``{term: weight}`` whose step reward is the weighted sum of its
    terms (each a `REWARD_TERMS` name or a ``@ti.func`` ``f(robot_start, robot_end,
    object_start, object_end) -> scalar`` of read-back structs, `kernels.rewards.build_rewards`);
    `terminations`: thresholds by name (simulation units), e.g. ``{"goal_x": 2.8,
    "goal_bonus": 1.0}``, applied after the sum; `task_object`: the world object the reward
    terms read (a package, a beam). `task_id`: a name and a version, e.g. ``MyWalker-v0``.
    Returns the `Task`.
    """
    if not isinstance(task_id, str) or not TASK_ID_FORM.fullmatch(task_id):
        raise ValueError(f"task_id must be a name and a version such as MyWalker-v0 (letters, digits, _), "
                         f"got {task_id!r}")
    if task_id in TASK_IDS:
        raise ValueError(f"{task_id} is a built-in task; choose another id")
    if has_task(task_id):
        raise ValueError(f"{task_id} is already registered")
    import gymnasium as gym

    env_id = f"{NAMESPACE}/{task_id}"
    if env_id in gym.registry:
        raise ValueError(f"{env_id} is already registered")
    spec = _world_spec(task_id, world)
    names = spec.names
    x, y = (int(v) for v in robot_origin)
    if isinstance(max_episode_steps, bool) or int(max_episode_steps) < 1:
        raise ValueError(f"{task_id}: max_episode_steps must be a positive integer, got {max_episode_steps!r}")
    unknown = sorted(set(terminations or {}) - set(TERMINATION_TERMS))
    if unknown:
        raise ValueError(f"{task_id}: unknown termination term(s) {unknown}; the catalogue: "
                         f"{', '.join(TERMINATION_TERMS)}")
    if task_object is not None and task_object not in names:
        raise ValueError(f"{task_id}: task_object {task_object!r} is not an object of the world "
                         f"(objects: {', '.join(names)})")
    values = {k: float(v) for k, v in (terminations or {}).items()}
    if not all(np.isfinite(list(values.values()))):
        raise ValueError(f"{task_id}: termination thresholds must be finite numbers, got {values}")
    kind, terms = _reward(task_id, reward)
    task = Task(task_id, _observation(task_id, observation, names), RewardRule(kind, task_object, values, terms),
                description=description,
                world=TaskWorld(task_id, "", (x, y), int(max_episode_steps), world_spec=spec))
    compile_rule(task_id, task.rule, task.observation)  # the kernel takes it (raises otherwise)
    gym.register(id=env_id, entry_point="taichi_vox.gym.env:make_env",
                 vector_entry_point="taichi_vox.gym.vector:VoxelVectorEnv",
                 max_episode_steps=int(max_episode_steps), kwargs={"task_id": task})
    add_custom_task(task)  # known by its id from now on: evaluate, evolve, ppo, view (`envs.tasks.registry`)
    caller = sys._getframe(1).f_globals  # the module that registered it, for `load_env_module`
    _REGISTRARS[task_id] = (str(caller.get("__name__", "")), _resolved(caller.get("__file__")))
    return task


_REGISTRARS: dict[str, tuple[str, str]] = {}  # task id -> (module name, resolved file) of the caller


def _resolved(path) -> str:
    return str(Path(path).expanduser().resolve()) if path else ""


_LOADED_MODULES: dict[str, tuple[str, ...]] = {}  # --env-module spec (resolved) -> the task ids it registered


def load_env_modules(specs) -> tuple[str, ...]:
    """`load_env_module` of each spec in turn (what a Ray worker of `tvox grid --env-module`
    runs before its group, so that it knows the tasks the command's process registered); the ids
    they registered."""
    return tuple(t for spec in specs for t in load_env_module(spec))


def load_env_module(spec: str) -> tuple[str, ...]:
    """Import a Python file (``tasks.py``, ``path/to/tasks.py``) or a module (``my_pkg.tasks``)
    that calls `register_task`, once per process, and return the ids it registered; each is
    recorded with where it came from (`envs.tasks.registry.CUSTOM_TASK_SOURCES`: an absolute
    path, or the module's name), which a run's config.json keeps. ValueError (one line) for a
    file or module that is not there, that fails to import, or that registers no task."""
    import importlib
    import importlib.util

    text = str(spec).strip()
    is_file = text.endswith(".py") or "/" in text or "\\" in text
    key = str(Path(text).expanduser().resolve()) if is_file else text
    if key in _LOADED_MODULES:
        for t in _LOADED_MODULES[key]:
            CUSTOM_TASK_SOURCES[t] = key  # (the spec named last is what a run records)
        return _LOADED_MODULES[key]
    def registered_by_it() -> tuple[str, ...]:
        return tuple(t for t, (name, file) in _REGISTRARS.items() if (file == key if is_file else name == key))

    done = registered_by_it()  # imported already (as another module name, or by Python code)
    if done:
        for t in done:
            CUSTOM_TASK_SOURCES[t] = key
        _LOADED_MODULES[key] = done
        return done
    try:
        if is_file:
            path = Path(key)
            if not path.is_file():
                raise ValueError(f"--env-module {text}: no such Python file")
            name = f"taichi_vox_env_module_{hashlib.sha256(key.encode()).hexdigest()[:12]}"
            module_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module
            sys.path.insert(0, str(path.parent))  # its own imports of files beside it
            try:
                module_spec.loader.exec_module(module)
            except BaseException:
                sys.modules.pop(name, None)
                raise
            finally:
                sys.path.remove(str(path.parent))
        else:
            importlib.import_module(text)
    except ValueError as exc:
        if str(exc).startswith("--env-module"):
            raise
        raise ValueError(f"--env-module {text}: {exc}") from None
    except ModuleNotFoundError as exc:
        raise ValueError(f"--env-module {text}: {exc} (give a .py file path or an importable module name)") from None
    except Exception as exc:  # noqa: BLE001 - whatever the user's file raises is one line naming it
        raise ValueError(f"--env-module {text}: importing it failed: {type(exc).__name__}: {exc}") from None
    added = registered_by_it()
    if not added:
        raise ValueError(f"--env-module {text}: it registers no task (call taichi_vox.register_task in it)")
    for t in added:
        CUSTOM_TASK_SOURCES[t] = key
    _LOADED_MODULES[key] = added
    return added
