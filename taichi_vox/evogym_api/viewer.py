"""`EvoViewer`: EvoGym's viewer API, drawn headless into arrays.

``render('img')`` / ``render('rgb_array')`` return an (H, W, 3) uint8 frame of the cells as
filled quads (materials coloured as `gym.rendering` colours them). There is no window, so
``'screen'`` and ``'human'`` are refused in one line. `track_objects` centres the view on the
tracked objects' bounding box grown by the tracking padding and scale, as EvoGym's tracking
does, without its smoothing over past frames (so a frame depends only on the state drawn).
With a batched `EvoSim` the viewer draws env `env` (default 0).
"""
from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from ..gym.rendering import MATERIAL_RGB
from .sim import EvoSim

IMAGE_MODES = ("img", "rgb_array")
WINDOW_MODES = ("screen", "human")
TRACKING_SETTINGS = ("padding", "scale", "lock_x", "lock_y", "lock_width", "lock_height")


class EvoViewer:
    """Frames of an `EvoSim` (EvoGym's constructor arguments; `target_rps` is accepted and
    ignored: frames are drawn on demand)."""

    def __init__(self, sim_to_view: EvoSim, target_rps: int | None = 50, pos: tuple[float, float] = (12, 4),
                 view_size: tuple[float, float] = (40, 20), resolution: tuple[int, int] = (1200, 600),
                 env: int = 0) -> None:
        if not isinstance(sim_to_view, EvoSim):
            raise TypeError(f"EvoViewer views an EvoSim, got {type(sim_to_view).__name__}")
        if not 0 <= int(env) < sim_to_view.num_envs:
            raise ValueError(f"env {env} is not one of the simulation's {sim_to_view.num_envs} env(s)")
        self._sim = sim_to_view
        self._env = int(env)
        self._tracking: list[str] = []
        self._padding = (5.0, 3.0)
        self._scale = (0.2, 0.2)
        self._locks: dict[str, float] = {}
        self.set_pos(pos)
        self.set_view_size(view_size)
        self.set_resolution(resolution)

    def set_pos(self, pos: tuple[float, float]) -> None:
        """The camera's centre, in voxels (x, y)."""
        self._pos = _pair(pos, "pos", float)

    def set_view_size(self, view_size: tuple[float, float]) -> None:
        """How many voxels the frame spans (width, height)."""
        self._view = _pair(view_size, "view_size", float)

    def set_resolution(self, resolution: tuple[int, int]) -> None:
        """The frame's size in pixels (width, height)."""
        self._resolution = _pair(resolution, "resolution", int)

    def set_target_rps(self, target_rps: int | None) -> None:
        """Accepted for EvoGym code; frames are drawn on demand."""

    def track_objects(self, *objects: str) -> None:
        """Objects the view follows (checked against the simulation's names)."""
        names = self._sim.object_names()
        for name in objects:
            if name not in names:
                raise ValueError(f"{name} is not a valid object name")
        self._tracking = list(objects)

    def set_tracking_settings(self, **settings) -> None:
        """EvoGym's padding, scale and locks (lock_x / lock_y / lock_width / lock_height: a
        number, or False to unlock)."""
        for arg, value in settings.items():
            if arg not in TRACKING_SETTINGS:
                raise ValueError(f"invalid tracking setting argument {arg}. The valid arguments are "
                                 f"{list(TRACKING_SETTINGS)}")
            if arg in ("padding", "scale"):
                pair = _pair(value, arg, float)
                if arg == "padding":
                    self._padding = pair
                else:
                    self._scale = pair
            elif value is False:
                self._locks.pop(arg, None)
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{arg} can only have values of *numeric* or *False*. Got {value}")
            else:
                self._locks[arg] = float(value)

    def show_debug_window(self) -> None:
        raise ValueError(_NO_WINDOW)

    def hide_debug_window(self) -> None:
        """Nothing to hide: there is no window."""

    def close(self) -> None:
        """Nothing to close: frames are drawn headless."""

    def _view_box(self) -> tuple[float, float, float, float]:
        """(centre x, centre y, width, height) in voxels for the next frame."""
        x, y = self._pos
        w, h = self._view
        if self._tracking:
            time = self._sim.get_time()
            points = [self._sim.object_pos_at_time(time, name) for name in self._tracking]
            if self._sim.batched:
                points = [p[self._env] for p in points]
            pts = np.concatenate(points, axis=1)
            x0, y0 = pts.min(axis=1) - self._padding
            x1, y1 = pts.max(axis=1) + self._padding
            x0, x1 = x0 - self._scale[0] * (x1 - x0) / 2, x1 + self._scale[0] * (x1 - x0) / 2
            y0, y1 = y0 - self._scale[1] * (y1 - y0) / 2, y1 + self._scale[1] * (y1 - y0) / 2
            x, y, w, h = (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0
            # keep the frame's aspect: grow the short side
            W, H = self._resolution
            if w / h < W / H:
                w = h * W / H
            else:
                h = w * H / W
        x = self._locks.get("lock_x", x)
        y = self._locks.get("lock_y", y)
        w = self._locks.get("lock_width", w)
        h = self._locks.get("lock_height", h)
        return x, y, w, h

    def render(self, mode: str = "screen", verbose: bool = False, hide_background: bool = False,
               hide_grid: bool = False, hide_edges: bool = False, hide_voxels: bool = False) -> np.ndarray:
        """An (H, W, 3) uint8 frame for 'img' or 'rgb_array'."""
        if mode in WINDOW_MODES:
            raise ValueError(f"render mode {mode!r} needs a window, which taichi_vox does not open: "
                             f"use 'img' or 'rgb_array'")
        if mode not in IMAGE_MODES:
            raise ValueError(f"mode {mode} is not a valid mode. The valid modes are {list(IMAGE_MODES)}")
        cx, cy, vw, vh = self._view_box()
        W, H = self._resolution
        background = (255, 255, 255) if hide_background else (250, 244, 227)
        img = Image.new("RGB", (W, H), background)
        draw = ImageDraw.Draw(img)
        sx, sy = W / vw, H / vh
        if not hide_grid:
            for gx in range(int(np.floor(cx - vw / 2)), int(np.ceil(cx + vw / 2)) + 1):
                px = (gx - (cx - vw / 2)) * sx
                draw.line([(px, 0), (px, H)], fill=(232, 226, 210))
            for gy in range(int(np.floor(cy - vh / 2)), int(np.ceil(cy + vh / 2)) + 1):
                py = H - (gy - (cy - vh / 2)) * sy
                draw.line([(0, py), (W, py)], fill=(232, 226, 210))
        if not hide_voxels or not hide_edges:
            time = self._sim.get_time()
            pos = self._sim.pos_at_time(time)
            pos = pos[self._env] if self._sim.batched else pos
            px = (pos[0] - (cx - vw / 2)) * sx
            py = H - (pos[1] - (cy - vh / 2)) * sy
            corners, materials = self._sim.cell_quads()
            for quad, m in zip(corners, materials):
                xs, ys = px[quad], py[quad]
                if xs.max() < 0 or xs.min() > W or ys.max() < 0 or ys.min() > H:
                    continue
                draw.polygon(list(zip(xs.tolist(), ys.tolist())),
                             fill=None if hide_voxels else MATERIAL_RGB[int(m)],
                             outline=None if hide_edges else (90, 90, 90))
        return np.asarray(img, dtype=np.uint8)


_NO_WINDOW = "taichi_vox's EvoViewer draws headless: there is no window (render('img') returns the frame)"


def _pair(value, name: str, kind):
    try:
        a, b = value
        return kind(a), kind(b)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a pair of numbers, got {value!r}") from None
