"""The lazy deck's recording: the movable world's untouched trajectory, shared by a batch.

`shared_deck` runs a probe robot far from the world (`DECK.record`, every group simulated) and
keeps what the episode kernel's lazy deck (`deck`) follows: each dynamic point's state after
every env step and each group's boxes. It is cached per process (and per compiled kernel).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import taichi as ti

from ..envs.voxel_object import VOXEL, build_voxel_object
from ..envs.worlds import World
from ..physics_config import EVOGYM_PHYSICS, PhysicsConfig
from .batch import pack_robots
from .controller_plan import FIXED_PLAN
from .device_batch import DeviceBatch
from .layout import DECK, INSTANCE, MAX_GROUPS, WORLD_COUNT
from .runtime import compiled_cache, ensure_runtime, vector_ndarray


@dataclass(frozen=True)
class SharedDeck:
    """The movable world's trajectory when no robot is near it, shared by a batch.

    ``state`` (T+1, 3, D): position, velocity and finite-difference velocity of every dynamic
    world point after each env step; ``boxes`` (T, G, 8): per group and env step, the union of
    its surface cells' boxes over the step's substeps, then that box grown by the static cells
    touching the group's points (the box a robot must stay away from).
    """

    state: np.ndarray
    boxes: np.ndarray
    coupled: tuple[tuple[int, int], ...] = ()  # groups merged for it (`batch.pack_terrain`)


def _probe_robot(world: World):
    """One rigid voxel far to the right of the world: it never touches it."""
    x_cells = int(np.ceil(world.terrain.positions[:, 0].max() / VOXEL)) + 20
    return pack_robots([build_voxel_object(np.array([[1]]), (x_cells, 1))])


COUPLING_ROUNDS = 3  # recordings of a deck whose groups touch, merging the touching ones each time


@compiled_cache
@lru_cache(maxsize=8)
def shared_deck(world: World, precision: str, arch: str, steps: int,
                physics: PhysicsConfig = EVOGYM_PHYSICS) -> SharedDeck | None:
    """Record the untouched movable world of `world` for `steps` env steps (None when nothing
    moves, when a world places its objects per instance, or when there are more groups than a
    lazy deck tracks: then every instance simulates all of them).

    Groups that touch each other on the untouched trajectory (a contact couples them:
    Traverser-v0's stacked blocks) are merged and the deck recorded again: first those whose
    cells' boxes meet at some env step, then, if a contact still couples two, those whose boxes
    grown by the static cells touching their points meet.
    """
    arch = ensure_runtime(arch, precision)
    if not world.soft_terrain or getattr(world, "placements", None) is not None:
        return None
    probe = DeviceBatch(_probe_robot(world), world, precision, arch, lazy_deck=False, physics=physics)
    plain = probe.terrain.point_group
    coupled: tuple[tuple[int, int], ...] = ()
    for round_ in range(COUPLING_ROUNDS):
        probe.use_coupled_groups(coupled)
        t = probe.terrain
        if t.n_groups == 0 or t.n_groups > MAX_GROUPS:
            return None
        real = ti.f64 if precision == "f64" else ti.f32
        nt = int(t.count[WORLD_COUNT.dynamic_points])
        state = vector_ndarray(real, (steps + 1, 3, nt))
        boxes = np.tile(np.array([np.inf, -np.inf, np.inf, -np.inf] * 2, dtype=probe.real_np),
                        (steps, t.n_groups, 1))
        probe.run(steps, FIXED_PLAN, deck_mode=DECK.record, trace=(state, boxes), goal_x=np.inf)
        infl = t.influence_box
        boxes[:, :, 4] = np.minimum(boxes[:, :, 0], infl[:, 0])
        boxes[:, :, 5] = np.maximum(boxes[:, :, 1], infl[:, 1])
        boxes[:, :, 6] = np.minimum(boxes[:, :, 2], infl[:, 2])
        boxes[:, :, 7] = np.maximum(boxes[:, :, 3], infl[:, 3])
        if probe.istate[0, INSTANCE.violated] == 0:
            return SharedDeck(state.to_numpy(), boxes, coupled)
        touching = _touching_groups(boxes[:, :, 4 if round_ > 0 else 0:][:, :, :4])
        if len(touching) == 0:
            return None
        # the merged groups' pairs, named by a plain group of each (pack_terrain's numbering)
        dyn = plain >= 0
        plain_of = np.zeros(t.n_groups, dtype=np.int64)
        plain_of[t.point_group[dyn]] = plain[dyn]
        coupled = tuple(sorted(set(coupled) | {(int(plain_of[g]), int(plain_of[h])) for g, h in touching}))
    return None


def _touching_groups(boxes: np.ndarray) -> np.ndarray:
    """Pairs (g, h), g < h, of groups whose boxes (T, G, 4: x0 x1 y0 y1) meet at some step."""
    x0, x1, y0, y1 = (boxes[:, :, k] for k in range(4))
    meet = ((x0[:, :, None] <= x1[:, None, :]) & (x0[:, None, :] <= x1[:, :, None])
            & (y0[:, :, None] <= y1[:, None, :]) & (y0[:, None, :] <= y1[:, :, None])).any(axis=0)
    return np.argwhere(np.triu(meet, 1))



__all__ = ["SharedDeck", "shared_deck", "COUPLING_ROUNDS"]
