"""`EvoGymBase`: EvoGym's base class for custom environments, one env or N per kernel call.

A custom env written for ``evogym.envs.EvoGymBase`` runs with only its imports changed:
the same constructor (world, render_mode, render_options), `step` taking ``{robot name:
action}`` (clipped to [0.6, 1.6] as EvoGym clips) and returning the unstable flag, `reset`,
`sim`, `default_viewer`, `render`, the time and position readers, and the observation
helpers `get_vel_com_obs`, `get_pos_com_obs`, `get_relative_pos_obs`, `get_ort_obs`,
`get_floor_obs` and `get_ceil_obs`, with EvoGym's values.

Batched: ``num_envs=N`` (a keyword a subclass passes on) makes the simulation batched
(`EvoSim(world, num_envs=N)`): actions are (N, actuators), `step` returns (N,) flags, and
every helper returns its EvoGym value per env with a leading N axis. ``reset(options={"envs":
mask})`` resets some envs only (how `EvoTaskVectorEnv` autoresets). A task written with
``axis=-1`` means and ``[..., 0]`` indexing is then the same code for 1 and N envs.

Render modes: 'img' and 'rgb_array' (headless frames); EvoGym's 'screen' and 'human' open a
window every step, which is refused in one line.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..envs.evo_world import EvoWorld
from .sim import EvoSim
from .viewer import IMAGE_MODES, EvoViewer

RENDER_OPTIONS = ("verbose", "hide_background", "hide_grid", "hide_edges", "hide_voxels")


class EvoGymBase(gym.Env):
    """Base class of EvoGym-style environments over taichi_vox's kernel."""

    metadata = {"render_modes": list(IMAGE_MODES), "render_fps": 50}

    def __init__(self, world: EvoWorld, render_mode: str | None = None,
                 render_options: dict[str, Any] | None = None, num_envs: int | None = None,
                 **sim_options) -> None:
        if render_mode is not None and render_mode not in IMAGE_MODES:
            raise ValueError(f"render_mode={render_mode!r} is not offered (no window: frames are drawn headless); "
                             f"use 'img' or 'rgb_array', or None")
        unknown = set(render_options or {}) - set(RENDER_OPTIONS)
        if unknown:
            raise ValueError(f"unknown render option(s) {sorted(unknown)}: expected {list(RENDER_OPTIONS)}")
        self._sim = EvoSim(world, num_envs, **sim_options)
        self._default_viewer = EvoViewer(self._sim)
        self._render_mode = render_mode
        self._render_options = render_options
        self.render_mode = render_mode

    @property
    def num_envs(self) -> int:
        return self._sim.num_envs

    def step(self, action: dict[str, np.ndarray]):
        """Set each robot's action (clipped to [0.6, 1.6]) and step once; the unstable flag."""
        if not isinstance(action, dict):
            raise TypeError(f"EvoGymBase.step takes {{robot name: action}}, got {type(action).__name__}")
        for robot_name, a in action.items():
            self._sim.set_action(robot_name, np.clip(np.asarray(a, dtype=np.float64), 0.6, 1.6))
        return self._sim.step()

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Back to time 0; ``options={"envs": mask}`` resets only those envs of a batched env."""
        super().reset(seed=seed)
        envs = (options or {}).get("envs")
        self._sim.reset(envs) if envs is not None else self._sim.reset()

    @property
    def sim(self) -> EvoSim:
        return self._sim

    @property
    def default_viewer(self) -> EvoViewer:
        return self._default_viewer

    def render(self) -> np.ndarray | None:
        if self._render_mode is None:
            return None
        opts = {k: v for k, v in (self._render_options or {}).items() if k != "verbose"}
        return self._default_viewer.render(self._render_mode, **opts)

    def close(self) -> None:
        self._default_viewer.close()

    # --- EvoSim's readers -------------------------------------------------------------------------
    def get_actuator_indices(self, robot_name: str) -> np.ndarray:
        return self._sim.get_actuator_indices(robot_name)

    def get_dim_action_space(self, robot_name: str) -> int:
        return self._sim.get_dim_action_space(robot_name)

    def get_time(self):
        return self._sim.get_time()

    def pos_at_time(self, time) -> np.ndarray:
        return self._sim.pos_at_time(time)

    def vel_at_time(self, time) -> np.ndarray:
        return self._sim.vel_at_time(time)

    def object_pos_at_time(self, time, object_name: str) -> np.ndarray:
        return self._sim.object_pos_at_time(time, object_name)

    def object_vel_at_time(self, time, object_name: str) -> np.ndarray:
        return self._sim.object_vel_at_time(time, object_name)

    def object_orientation_at_time(self, time, object_name: str):
        return self._sim.object_orientation_at_time(time, object_name)

    # --- observation helpers (EvoGym's, with a leading env axis when batched) ------------------
    def get_pos_com_obs(self, object_name: str) -> np.ndarray:
        """(2,) mean position of the object's points, in voxels."""
        return np.mean(self._sim.object_pos_at_time(self.get_time(), object_name), axis=-1)

    def get_vel_com_obs(self, object_name: str) -> np.ndarray:
        """(2,) mean velocity of the object's points."""
        return np.mean(self._sim.object_vel_at_time(self.get_time(), object_name), axis=-1)

    def get_relative_pos_obs(self, object_name: str) -> np.ndarray:
        """(2n,) the points' positions relative to their mean: every x, then every y."""
        pos = self._sim.object_pos_at_time(self.get_time(), object_name)
        rel = pos - np.mean(pos, axis=-1, keepdims=True)
        return rel.reshape(*rel.shape[:-2], -1)

    def get_ort_obs(self, object_name: str) -> np.ndarray:
        """(1,) the object's orientation estimate."""
        return np.asarray(self.object_orientation_at_time(self.get_time(), object_name), dtype=np.float64)[..., None]

    def get_floor_obs(self, object_name: str, terrain_list: list[str], sight_dist: int,
                      sight_range: float = 5) -> np.ndarray | None:
        """(2 sight_dist + 1,) per voxel column around the object's COM, the height of the COM
        above the highest terrain point below it, capped at `sight_range` (EvoGym's rule)."""
        return self._sight(object_name, terrain_list, sight_dist, sight_range, below=True)

    def get_ceil_obs(self, object_name: str, terrain_list: list[str], sight_dist: int,
                     sight_range: float = 5) -> np.ndarray | None:
        """(2 sight_dist + 1,) per voxel column, the distance from the COM up to the lowest
        terrain point above it, capped at `sight_range`."""
        return self._sight(object_name, terrain_list, sight_dist, sight_range, below=False)

    def _sight(self, object_name, terrain_list, sight_dist, sight_range, below: bool):
        time = self.get_time()
        pos = self._sim.object_pos_at_time(time, object_name)
        if len(terrain_list) == 0:
            return None
        terrain = np.concatenate([self._sim.object_pos_at_time(time, name) for name in terrain_list], axis=-1)
        if not self._sim.batched:
            return _sight_one(pos, terrain, sight_dist, sight_range, below)
        return np.stack([_sight_one(p, t, sight_dist, sight_range, below) for p, t in zip(pos, terrain)])


def _sight_one(pos: np.ndarray, terrain: np.ndarray, sight_dist: int, sight_range: float, below: bool) -> np.ndarray:
    """EvoGym's floor (below) or ceiling observation of one env: pos (2, n), terrain (2, m)."""
    com = np.mean(pos, axis=1)
    terrain = terrain[:, terrain[0] > com[0] - (sight_dist + 0.5)]
    terrain = terrain[:, terrain[0] < com[0] + (sight_dist + 0.5)]
    terrain = terrain[:, terrain[1] < com[1]] if below else terrain[:, terrain[1] > com[1]]
    edge = np.zeros(sight_dist * 2 + 1) + (-sight_range if below else sight_range) + com[1]
    for i in range(-sight_dist, sight_dist + 1):
        column = terrain[1, (terrain[0] > com[0] + (i - 0.5)) & (terrain[0] < com[0] + (i + 0.5))]
        if column.size:
            edge[i + sight_dist] = column.max() if below else column.min()
    return np.clip(com[1] - edge if below else edge - com[1], 0, sight_range)
