"""One room per task family (issue 20, item 1): each task's placement, episode limit, observation
layout and rule table are written in its family module; the registry is the one list of task ids
and the paper's two worlds come from it; a task added as one row builds and steps."""
import ast
import functools
import pathlib
from dataclasses import replace

import numpy as np
import pytest

import taichi_vox
from taichi_vox.envs.body_utils import BASELINE_ENV_NAMES
from taichi_vox.envs.task_worlds import TASK_WORLDS, task_info, task_world
from taichi_vox.envs.tasks import locomotion, manipulation, shape
from taichi_vox.envs.tasks.registry import EVOGYM_ORDER, FAMILIES, PAPER_WORLDS, TASK_IDS, TASKS, collect, get_task
from taichi_vox.envs.worlds import get_world

PACKAGE = pathlib.Path(taichi_vox.__file__).parent
FAMILY_FILES = {"locomotion": locomotion.__file__, "manipulation": manipulation.__file__, "shape": shape.__file__}
REGISTRY_FILE = PACKAGE / "envs" / "tasks" / "registry.py"
# where else an id may be named: the kernels' list of tasks evaluate cannot score (their random
# starts), Catcher-v0's world of every placement, and Walker-v0's world file, which Catcher-v0 loads
ALSO_NAMED = {
    "Catcher-v0": {PACKAGE / "kernels" / "rewards.py", PACKAGE / "envs" / "worlds.py"},
    "BidirectionalWalker-v0": {PACKAGE / "kernels" / "rewards.py"},
    "Walker-v0": {PACKAGE / "envs" / "tasks" / "manipulation.py"},
}
BIPED = np.array([[3, 3, 3], [3, 0, 3]])


@functools.cache
def _string_literals() -> dict[pathlib.Path, frozenset]:
    """Every string constant of every module of the package, by file."""
    return {path: frozenset(n.value for n in ast.walk(ast.parse(path.read_text()))
                            if isinstance(n, ast.Constant) and isinstance(n.value, str))
            for path in PACKAGE.rglob("*.py")}


def _family_of(task_id: str) -> list[str]:
    return [name for name, table in FAMILIES.items() if task_id in table]


def test_ids_follow_evogym_and_each_is_defined_once():
    assert TASK_IDS == EVOGYM_ORDER == tuple(BASELINE_ENV_NAMES) and len(TASK_IDS) == 32
    assert all(len(_family_of(t)) == 1 for t in TASK_IDS)
    with pytest.raises(RuntimeError, match="'Walker-v0' is defined twice"):
        collect([FAMILIES["locomotion"], {"Walker-v0": TASKS["Walker-v0"]}])


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_placement_limit_observation_and_rule_come_from_one_family_module(task_id):
    (family,) = _family_of(task_id)
    task = TASKS[task_id]
    assert FAMILIES[family][task_id] is task  # the family's own Task: observation, rule and world
    assert task.world is not None and task.world.task_id == task_id
    assert TASK_WORLDS[task_id] is task.world and task_info(task_id) is task.world  # the builder reads it
    if family == "locomotion":
        assert task.world == locomotion.LOCOMOTION_SPECS[task_id].world
    elif family == "manipulation":
        assert task.world is manipulation.WORLDS[task_id] and task.rule is manipulation.RULES[task_id]
    # nowhere else in the package is the task written down (its id a literal), save the registry's
    # EvoGym order and the few uses listed in ALSO_NAMED
    named = {path for path, literals in _string_literals().items() if task_id in literals}
    assert named - ALSO_NAMED.get(task_id, set()) == {pathlib.Path(FAMILY_FILES[family]), REGISTRY_FILE}


def test_paper_worlds_come_from_the_registry():
    assert dict(PAPER_WORLDS) == {"walker": "Walker-v0", "bridge": "BridgeWalker-v0"}
    for name, task_id in PAPER_WORLDS.items():
        world = get_world(name)
        goal = get_task(task_id).rule.values["goal_x"]
        assert world.goal_x == goal and world.robot_origin == task_info(task_id).robot_origin
    assert get_world("walker").goal_x == 99 * 0.1 and get_world("bridge").goal_x == 60 * 0.1


def test_unknown_task_message_is_the_one_message():
    for call in (get_task, task_info):
        with pytest.raises(ValueError, match=r"^unknown task 'Walker-v9'; valid ids: Walker-v0, BridgeWalker-v0"):
            call("Walker-v9")


@pytest.mark.slow
def test_a_locomotion_task_written_as_one_more_row_builds_and_steps():
    """A copy of Walker-v0's row under another id and a 7-step limit, collected with the families
    by the registry's own `collect` (the registry itself unchanged), steps as Walker-v0 does."""
    from taichi_vox.gym.vector import VoxelVectorEnv

    spec = replace(locomotion.LOCOMOTION_SPECS["Walker-v0"], task_id="Strider-v0", world_file="Walker-v0",
                   max_episode_steps=7)
    tasks = collect([*FAMILIES.values(), {"Strider-v0": locomotion.locomotion_task(spec)}])
    assert tuple(tasks) == (*EVOGYM_ORDER, "Strider-v0") and "Strider-v0" not in TASKS
    world, origin = task_world(tasks["Strider-v0"], body=BIPED)
    assert world.name == "Strider-v0" and origin == (1, 1) and world.names == ("ground", "robot")

    new = VoxelVectorEnv(tasks["Strider-v0"], 2, body=BIPED, arch="cpu")
    old = VoxelVectorEnv("Walker-v0", 2, body=BIPED, arch="cpu", max_episode_steps=7)
    assert new.max_episode_steps == 7 and new.observation_space.shape == old.observation_space.shape
    rng = np.random.default_rng(0)
    for env in (new, old):
        env.reset(seed=0)
    for k in range(7):
        action = rng.uniform(0.6, 1.6, size=new.action_space.shape)
        (o1, r1, t1, u1, _), (o0, r0, t0, u0, _) = new.step(action), old.step(action)
        np.testing.assert_array_equal(o1, o0)
        np.testing.assert_array_equal(r1, r0)
        assert (t1 == t0).all() and (u1 == u0).all() and u1.all() == (k == 6)
    new.close()
    old.close()
