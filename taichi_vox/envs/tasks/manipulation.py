"""EvoGym 2.0.0's object-manipulation tasks and BidirectionalWalker-v0, as data.

=======================  ============================  ===============
task id                  EvoGym class                  file
=======================  ============================  ===============
Carrier-v0               CarrySmallRect                manipulate.py
Carrier-v1               CarrySmallRectToTable         manipulate.py
Pusher-v0                PushSmallRect                 manipulate.py
Pusher-v1                PushSmallRectOnOppositeSide   manipulate.py
Thrower-v0               ThrowSmallRect                manipulate.py
Catcher-v0               CatchSmallRect                manipulate.py
BeamToppler-v0           ToppleBeam                    manipulate.py
BeamSlider-v0            SlideBeam                     manipulate.py
Lifter-v0                LiftSmallRect                 manipulate.py
BidirectionalWalker-v0   BiWalk                        multi_goal.py
=======================  ============================  ===============

Conventions: simulation units (0.1 per voxel). ``r`` is the robot's COM (mean of its points),
``o`` the task object's (``package`` or ``beam``); suffix 0 = at the step's start
(``view.before``), 1 = at its end (``view.after``); ``v_r``, ``v_o`` are COM velocities at the
end; ``ort_o`` is EvoGym's orientation estimate of the object (`sensing.orientation`, against
the reset state ``view.initial``); ``rel`` is the robot's points minus its COM, all x offsets
then all y offsets (2 n entries for n points). Every task also applies EvoGym's instability rule:
on an unstable step (``after == before``) the reward gets -3 and the episode terminates, before
the goal checks below (which still apply). Thresholds are EvoGym's expressions (``99 * 0.1``...).

Placement and episode limit (``WORLDS``, from EvoGym 2.0.0's ``evogym/__init__.py`` and
``evogym/envs/manipulate.py``): the world file, the robot's cell and ``max_episode_steps`` of
each task; Catcher-v0 uses Walker-v0's world and adds its package (package.json) and two pegs
(peg.json) in code, shifted by its drawn offset (`catcher_objects`).

Randomness (EvoGym draws from Python's global ``random``; here from the ``rng`` given to
``init_state``):

- Catcher-v0: the package/peg offset (dx, dy), dx in -6..4 and dy in 0..5, kept in
  ``state["offsets"]`` (N, 2); it changes the world, not the task functions: the simulation
  side places the package and pegs with `catcher_offsets(state, i)` and `catcher_objects`.
- BidirectionalWalker-v0: the goal x positions (voxels), ``randrange(20, 50)`` drawn from x = 35
  until the summed distance reaches 100 voxels, kept in ``state["goals"]`` (N, 64) int (-1 past
  ``state["n_goals"]``; a fixed width so that rows of a resetting environment can be replaced by
  a fresh ``init_state`` row), with ``state["goal"]`` the current goal index. **Call
  ``observe`` before ``outcome`` for a step**, as EvoGym computes the observation before the
  reward: the observation reports the goal index (and goal) at the step's start, and
  ``outcome`` then advances ``state["goal"]`` in place.
"""
from __future__ import annotations

import random

import numpy as np

from ..constants import GOAL_BONUS, VOXEL_SIZE
from .base import ObsPart, PlacedObject, RewardRule, Task, TaskWorld


# ----------------------------------------------------------------------------- rewards
# Each task's thresholds, written once: the kernel reads them as layout.TASK_PARAMS, the reward
# functions below (the NumPy reference) from the same table.
V = VOXEL_SIZE
RULES: dict[str, RewardRule] = {
    "Carrier-v0": RewardRule("carrier_v0", "package", {"low_y": 3.0 * V, "goal_x": 99 * V, "goal_bonus": GOAL_BONUS}),
    "Carrier-v1": RewardRule("carrier_v1", "package", {"target_x": 40 * V, "low_y": 6.0 * V, "low_y_far": 4.0 * V,
                                                       "switch_x": 20 * V}),
    "Pusher-v0": RewardRule("push", "package", {"low_y": 0.0 * V, "goal_x": 99 * 0.1, "goal_bonus": GOAL_BONUS}),
    "Pusher-v1": RewardRule("push", "package", {"low_y": 0.0 * V, "goal_x": 69 * V, "goal_bonus": GOAL_BONUS}),
    "Thrower-v0": RewardRule("thrower", "package"),
    "Catcher-v0": RewardRule("catcher", "package", {"low_y": 5.0 * V}),
    "BeamToppler-v0": RewardRule("toppler", "beam", {"object_goal_x": 2 * V, "goal_bonus": GOAL_BONUS}),
    "BeamSlider-v0": RewardRule("slider", "beam", {"object_goal_x": 2 * V, "goal_bonus": GOAL_BONUS}),
    "Lifter-v0": RewardRule("lifter", "package", {"target_x": 5.5 * V, "low_y": 3 * V}),
    "BidirectionalWalker-v0": RewardRule("biwalk", None, {"goal_bonus": GOAL_BONUS}),
}


# ----------------------------------------------------------------------------- Catcher's offsets
# Catcher-v0 draws the package's offset with random.randint(-6, 4) and random.randint(0, 5)
# (both ends included) every time the env is built or reset.
CATCHER_DX_RANGE = (-6, 4)
CATCHER_DY_RANGE = (0, 5)
CATCHER_DEFAULT_OFFSETS = (0, 0)  # no offset: the cells EvoGym's code names before adding one


def draw_catcher_offsets(rng: random.Random | np.random.Generator) -> tuple[int, int]:
    """Draw Catcher-v0's (dx, dy) in EvoGym's ranges, both ends included.

    A `random.Random` is called exactly as EvoGym calls the `random` module (randint for dx,
    then for dy), so `random.Random(s)` reproduces EvoGym after `random.seed(s)`.
    """
    (dx_lo, dx_hi), (dy_lo, dy_hi) = CATCHER_DX_RANGE, CATCHER_DY_RANGE
    if isinstance(rng, random.Random):
        dx = rng.randint(dx_lo, dx_hi)
        return dx, rng.randint(dy_lo, dy_hi)
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(dx_lo, dx_hi + 1)), int(rng.integers(dy_lo, dy_hi + 1))
    raise TypeError(f"rng must be a random.Random or numpy Generator, got {type(rng).__name__}")


def catcher_objects(offsets: tuple[int, int] = CATCHER_DEFAULT_OFFSETS) -> tuple[PlacedObject, ...]:
    """Catcher-v0's package (package.json) and two pegs (peg.json), shifted by (dx, dy)."""
    dx, dy = offsets
    (dx_lo, dx_hi), (dy_lo, dy_hi) = CATCHER_DX_RANGE, CATCHER_DY_RANGE
    if not (dx_lo <= dx <= dx_hi and dy_lo <= dy <= dy_hi):
        raise ValueError(f"catcher_offsets {offsets!r} outside EvoGym's ranges dx {dx_lo}..{dx_hi}, dy {dy_lo}..{dy_hi}")
    return (
        PlacedObject("package", "package", 21 + dx, 41 + dy),
        PlacedObject("peg", "peg1", 17 + dx, 39 + dy),
        PlacedObject("peg", "peg2", 19 + dx, 25 + dy),
    )


def catcher_init_state(rng: np.random.Generator, n: int) -> dict:
    """Catcher-v0's per-environment offsets (N, 2) int: dx in -6..4, dy in 0..5 (ends included,
    as EvoGym's ``random.randint``), drawn from ``rng``."""
    (dx_lo, dx_hi), (dy_lo, dy_hi) = CATCHER_DX_RANGE, CATCHER_DY_RANGE
    dx = rng.integers(dx_lo, dx_hi + 1, size=n)
    dy = rng.integers(dy_lo, dy_hi + 1, size=n)
    return {"offsets": np.stack([dx, dy], axis=1).astype(np.int64)}


def catcher_offsets(state: dict, i: int) -> tuple[int, int]:
    """Environment i's Catcher-v0 (dx, dy), for ``envs.task_worlds.task_world(..., catcher_offsets=)``."""
    dx, dy = state["offsets"][i]
    return int(dx), int(dy)


# ----------------------------------------------------------------------------- BidirectionalWalker-v0
BIWALK_START = 35  # voxels: where EvoGym's goal walk starts counting distance
BIWALK_RANGE = (20, 50)  # randrange(20, 50): 20..49
BIWALK_DISTANCE = 100  # voxels of summed goal-to-goal distance
BIWALK_MAX_GOALS = 64  # state width; about 10 goals are drawn on average


def biwalk_init_state(rng: np.random.Generator, n: int) -> dict:
    """Goals as EvoGym's ``set_random_goals(20, 50, 100)`` draws them, for n environments.

    Draws 64 candidates for every environment at once and keeps, per environment, the goals up
    to the first whose summed distance from x = 35 reaches 100 voxels."""
    lo, hi = BIWALK_RANGE
    width = BIWALK_MAX_GOALS
    draws = rng.integers(lo, hi, size=(n, width))
    while True:  # an environment whose goals do not reach 100 voxels in 64 draws redraws them
        prev = np.concatenate([np.full((n, 1), BIWALK_START), draws[:, :-1]], axis=1)
        reached = np.cumsum(np.abs(draws - prev), axis=1) >= BIWALK_DISTANCE
        short = ~reached.any(axis=1)
        if not short.any():
            break
        draws[short] = rng.integers(lo, hi, size=(int(short.sum()), width))
    n_goals = reached.argmax(axis=1) + 1
    goals = np.where(np.arange(width)[None, :] < n_goals[:, None], draws, -1)
    return {"goals": goals.astype(np.int64), "n_goals": n_goals.astype(np.int64),
            "goal": np.zeros(n, dtype=np.int64)}


# ----------------------------------------------------------------------------- placement
# world file, robot cell, episode limit (EvoGym's max_episode_steps)
WORLDS: dict[str, TaskWorld] = {
    "BidirectionalWalker-v0": TaskWorld("BidirectionalWalker-v0", "BidirectionalWalker-v0", (33, 1), 1000),
    "Carrier-v0": TaskWorld("Carrier-v0", "Carrier-v0", (1, 1), 500),
    "Carrier-v1": TaskWorld("Carrier-v1", "Carrier-v1", (1, 4), 1000),
    "Pusher-v0": TaskWorld("Pusher-v0", "Pusher-v0", (1, 1), 500),
    "Pusher-v1": TaskWorld("Pusher-v1", "Pusher-v1", (13, 1), 600),
    "Thrower-v0": TaskWorld("Thrower-v0", "Thrower-v0", (1, 1), 300),
    "Catcher-v0": TaskWorld("Catcher-v0", "Walker-v0", (22, 1), 400, catcher_objects(), objects_at=catcher_objects),
    "BeamToppler-v0": TaskWorld("BeamToppler-v0", "BeamToppler-v0", (1, 1), 1000),
    "BeamSlider-v0": TaskWorld("BeamSlider-v0", "BeamSlider-v0", (1, 1), 1000),
    "Lifter-v0": TaskWorld("Lifter-v0", "Lifter-v0", (2, 3), 300),
}


# ----------------------------------------------------------------------------- tasks
_BELOW = "+ 10 (o_y1 - o_y0) if o_y1 < {h}"


def _table(task_id, obj, obs, size, reward, done) -> str:
    return (f"{task_id} (object: {obj})\n"
            f"  observation  {obs}  size {size}\n"
            f"  reward       {reward}; -3 if unstable\n"
            f"  terminated   unstable{'; ' + done if done else ''}")


_SPECS = (
    ("Carrier-v0", "package", "package", 6,
     "0.5 (o_x1 - o_x0) + 0.5 (r_x1 - r_x0) " + _BELOW.format(h="0.3") + "; +1 at the goal",
     "r_x1 > 99 * 0.1 (goal)"),
    ("Carrier-v1", "package", "package", 6,
     "|4.0 - r_x0| - |4.0 - r_x1| " + _BELOW.format(h="(0.4 if o_x1 > 2.0 else 0.6)")
     + " (EvoGym's package-to-4.85 term is computed and overwritten)", ""),
    ("Pusher-v0", "package", "package", 6,
     "0.75 (o_x1 - o_x0) + 0.5 (r_x1 - r_x0) + |r_x0 - o_x0| - |r_x1 - o_x1| " + _BELOW.format(h="0")
     + "; +1 at the goal", "r_x1 > 99 * 0.1 (goal)"),
    ("Pusher-v1", "package", "package", 6,
     "as Pusher-v0; +1 at the goal", "r_x1 > 69 * 0.1 (goal)"),
    ("Thrower-v0", "package", "package", 6,
     "o_x1 - o_x0 + p, p = 0.25 (r_x0 - r_x1), negated when r_x1 < 0", ""),
    ("Catcher-v0", "package", "relative_first", 7,
     "|r_x0 - o_x0| - |r_x1 - o_x1| " + _BELOW.format(h="0.5"), ""),
    ("BeamToppler-v0", "beam", "relative_first", 7,
     "|o_x0 - r_x0| - |o_x1 - r_x1| + |o_x1 - o_x0| + 3 |o_y1 - o_y0| + 10 (o_y0 - o_y1); +1 at the goal",
     "o_x1 < 2 * 0.1 (goal)"),
    ("BeamSlider-v0", "beam", "relative_first", 7,
     "|o_x0 - r_x0| - |o_x1 - r_x1| + (o_x1 - o_x0); +1 at the goal",
     "o_x1 < 2 * 0.1 (goal, as EvoGym: the beam left of x = 2 voxels although the reward pays +x)"),
    ("Lifter-v0", "package", "lift", 7,
     "10 (o_y1 - o_y0) + 10 (|0.55 - o_x0| - |0.55 - o_x1|) + 20 (r_y1 - r_y0) if r_y1 < 0.3", ""),
)


def _obs_parts(layout: str, obj: str) -> tuple[ObsPart, ...]:
    """The three observation layouts of EvoGym's manipulation classes, as the kernel's parts."""
    rel = ObsPart("rel")
    if layout == "package":  # PackageBase.get_obs + rel
        return ObsPart("vel"), ObsPart("delta", obj), ObsPart("vel", obj), rel
    if layout == "lift":
        return ObsPart("vel"), ObsPart("delta", obj), ObsPart("vel", obj), ObsPart("ort", obj), rel
    return ObsPart("delta", obj), ObsPart("vel"), ObsPart("vel", obj), ObsPart("ort", obj), rel


OBSERVATION_TEXT = {"package": "[v_r (2), o1 - r1 (2), v_o (2), rel (2n)]",
                    "lift": "[v_r (2), o1 - r1 (2), v_o (2), ort_o (1), rel (2n)]",
                    "relative_first": "[o1 - r1 (2), v_r (2), v_o (2), ort_o (1), rel (2n)]"}
LAYOUTS = {spec[0]: spec[2] for spec in _SPECS}  # task id -> its observation layout (the reference reads it)


def _manip_task(task_id, obj, layout, head, reward_doc, done_doc) -> Task:
    return Task(
        task_id=task_id,
        observation=_obs_parts(layout, obj),
        rule=RULES[task_id],
        init_state=catcher_init_state if task_id == "Catcher-v0" else None,
        description=_table(task_id, obj, OBSERVATION_TEXT[layout], f"{head} + 2n", reward_doc, done_doc),
        world=WORLDS[task_id],
    )


MANIPULATION_TASKS: dict[str, Task] = {spec[0]: _manip_task(*spec) for spec in _SPECS}
MANIPULATION_TASKS["BidirectionalWalker-v0"] = Task(
    task_id="BidirectionalWalker-v0",
    observation=(ObsPart("vel"), ObsPart("rel"), ObsPart("goal_index"), ObsPart("goal_x")),
    rule=RULES["BidirectionalWalker-v0"],
    init_state=biwalk_init_state,
    description=(
        "BidirectionalWalker-v0 (goals g_k, voxels; k = goal index at the step's start)\n"
        "  observation  [v_r (2), rel (2n), k (1), 0.1 g_k, 0.1 g_k - r_x1]  size 5 + 2n\n"
        "  reward       |0.1 g - r_x0| - |0.1 g - r_x1| for the last goal evaluated (a goal with\n"
        "               |0.1 g - r_x1| < 0.2 is passed and the next one evaluated too); -3 if unstable;\n"
        "               +1 when the last goal is passed\n"
        "  terminated   unstable; all goals passed"),
    world=WORLDS["BidirectionalWalker-v0"],
)

__all__ = ["CATCHER_DEFAULT_OFFSETS", "CATCHER_DX_RANGE", "CATCHER_DY_RANGE", "LAYOUTS", "MANIPULATION_TASKS", "RULES",
           "WORLDS", "biwalk_init_state", "catcher_init_state", "catcher_objects", "catcher_offsets",
           "draw_catcher_offsets"]
