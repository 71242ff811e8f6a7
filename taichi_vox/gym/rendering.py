"""Headless frames of one environment (no OpenGL, no display): cells drawn as filled quads
from the simulated points, in a window that follows the robot."""
from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

RENDER_MODES = ("rgb_array", "img")


def check_render_mode(mode) -> None:
    """Refuse a render mode that is not offered, in one line naming those that are."""
    if mode is None or mode in RENDER_MODES:
        return
    why = " (no window: frames are drawn headless, get them from env.render())" if mode == "human" else ""
    raise ValueError(f"render_mode={mode!r} is not offered{why}: use 'rgb_array' or 'img', or None")
# fill colours by material: empty, rigid, soft, horizontal actuator, vertical actuator, fixed
MATERIAL_RGB = ((255, 255, 255), (38, 38, 38), (191, 191, 191), (253, 142, 62), (109, 175, 214), (20, 20, 20))
FRAME_SIZE = (640, 320)  # pixels (width, height)
VIEW_WIDTH = 4.0  # simulation units across the frame (40 voxels)


def render_frame(sim, i: int, mode: str = "rgb_array") -> np.ndarray:
    """An (H, W, 3) uint8 frame of environment i, centred on its robot."""
    check_render_mode(mode)
    pos = sim.point_state()[i, 0]
    n_robot = int(sim.robot_points()[i])
    com = pos[:n_robot].mean(axis=0)
    W, H = FRAME_SIZE
    scale = W / VIEW_WIDTH
    x0 = com[0] - VIEW_WIDTH / 2
    y0 = max(0.0, com[1] - 0.3 * H / scale) - 0.05  # keep the ground in view when near it
    img = Image.new("RGB", FRAME_SIZE, (255, 255, 255))
    draw = ImageDraw.Draw(img)
    corners, materials = sim.cell_quads(i)
    px = (pos[:, 0] - x0) * scale
    py = H - (pos[:, 1] - y0) * scale
    for quad, m in zip(corners, materials):
        xs, ys = px[quad], py[quad]
        if xs.max() < 0 or xs.min() > W or ys.max() < 0 or ys.min() > H:
            continue
        draw.polygon(list(zip(xs.tolist(), ys.tolist())), fill=MATERIAL_RGB[int(m)], outline=(90, 90, 90))
    return np.asarray(img, dtype=np.uint8)
