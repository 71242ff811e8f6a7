"""Headless drawing of voxel robots: body images, behaviour timelapses and GIFs.

Everything renders through matplotlib's Agg canvas directly (no pyplot, no global backend
change). Positions are in simulation units (one voxel = 0.1). A *frame* is a pair
``(robot_points (n, 2), terrain_points (m, 2) or None)`` -- the point positions of the robot
object and of the terrain object at one instant, indexed like ``VoxelObject.positions``
(``taichi_vox.evaluation.record_trajectory`` returns them stacked; pass its first two outputs
as ``frames=(robot_frames, terrain_frames)``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.colors import ListedColormap, to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Patch

# EvoGym-like material colours: empty, rigid, soft, horizontal actuator, vertical actuator, fixed
MATERIAL_COLORS = {
    0: "#FFFFFF",
    1: "#262626",
    2: "#BFBFBF",
    3: "#FD8E3E",
    4: "#6DAFD6",
    5: "#000000",
}
MATERIAL_NAMES = {0: "empty", 1: "rigid", 2: "soft", 3: "H actuator", 4: "V actuator", 5: "fixed"}
EDGE_COLOR = "#1A1A1A"


def new_figure(figsize=(6.0, 4.0), dpi: int = 100) -> Figure:
    """A matplotlib Figure attached to an Agg canvas (safe in headless processes)."""
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, out_dir, name: str) -> list[Path]:
    """Write `fig` as OUT_DIR/NAME.png and .pdf (150 dpi, white); returns both paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    for p in paths:
        fig.savefig(p, dpi=150, bbox_inches="tight", facecolor="white")
    return paths


def material_legend_handles(materials=(1, 2, 3, 4)) -> list:
    return [Patch(facecolor=MATERIAL_COLORS[m], edgecolor=EDGE_COLOR, label=MATERIAL_NAMES[m])
            for m in materials]


# ---------------------------------------------------------------- bodies (material matrices)

def draw_body(ax, body, *, grid_color: str = "#E6E6E6", edgecolor: str = "#FFFFFF",
              linewidth: float = 0.6, frame: bool = True) -> None:
    """Draw a material matrix (row 0 on top) as coloured squares in EvoGym colours."""
    b = np.asarray(body, dtype=np.int64)
    H, W = b.shape
    cmap = ListedColormap([MATERIAL_COLORS[m] for m in range(6)])
    ax.pcolormesh(np.arange(W + 1), np.arange(H + 1), b[::-1], cmap=cmap, vmin=-0.5, vmax=5.5,
                  edgecolors=edgecolor, linewidth=linewidth, shading="flat")
    ax.set_xlim(0, W)
    ax.set_ylim(0, H)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(frame)
        spine.set_color(grid_color if frame else "none")


# ---------------------------------------------------------------- deformed voxel objects

def draw_robot(ax, positions, cell_corners, cell_types, *, alpha: float = 1.0,
               edgecolor: str = EDGE_COLOR, linewidth: float = 0.4, zorder: float = 2.0,
               cells=None, colors: dict | None = None) -> PolyCollection:
    """Draw an object's cells as quads (corners TL, TR, BR, BL) in EvoGym colours.

    positions (n_points, 2), cell_corners (n_cells, 4) point indices, cell_types (n_cells,)
    material codes (0..5). `cells` optionally selects which cells to draw. Returns the
    PolyCollection added to `ax` (the axes limits are not changed).
    """
    pos = np.asarray(positions, dtype=float)
    corners = np.asarray(cell_corners, dtype=np.int64)
    types = np.asarray(cell_types, dtype=np.int64)
    if cells is not None:
        corners, types = corners[cells], types[cells]
    keep = types != 0
    corners, types = corners[keep], types[keep]
    colors = MATERIAL_COLORS if colors is None else {**MATERIAL_COLORS, **colors}
    quads = pos[corners] if len(corners) else np.zeros((0, 4, 2))
    face = [to_rgba(colors[int(t)], alpha) for t in types]
    coll = PolyCollection(quads, facecolors=face, edgecolors=[to_rgba(edgecolor, alpha)] * len(types),
                          linewidths=linewidth, zorder=zorder)
    ax.add_collection(coll)
    return coll


def draw_terrain(ax, terrain, terrain_points=None, xlim=None, *, alpha: float = 1.0,
                 zorder: float = 1.0, linewidth: float = 0.2) -> PolyCollection:
    """Draw a terrain VoxelObject (at `terrain_points`, default its rest positions), only the
    cells that overlap `xlim` when given."""
    pts = terrain.positions if terrain_points is None else np.asarray(terrain_points, dtype=float)
    cells = None
    if xlim is not None:
        cx = pts[terrain.cell_corners][:, :, 0]
        cells = np.flatnonzero((cx.max(axis=1) >= xlim[0]) & (cx.min(axis=1) <= xlim[1]))
    return draw_robot(ax, pts, terrain.cell_corners, terrain.cell_type, alpha=alpha,
                      zorder=zorder, linewidth=linewidth, cells=cells, edgecolor="#404040")


def _style_world_axes(ax, xlim, ylim, axis: bool) -> None:
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    if not axis:
        ax.set_axis_off()
    else:
        ax.set_xlabel("x (sim. units, voxel = 0.1)")


# ---------------------------------------------------------------- frames

def normalise_frames(frames) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Frames as a list of (robot_points (n, 2), terrain_points (m, 2) or None).

    Accepts that list, a list of bare (n, 2) robot arrays, a (T, n, 2) array, or a pair
    (robot_frames (T, n, 2), terrain_frames (T, m, 2) or None) as returned by
    `taichi_vox.evaluation.record_trajectory`.
    """
    if isinstance(frames, np.ndarray) and frames.ndim == 3:
        return [(f, None) for f in frames]
    if (isinstance(frames, (tuple, list)) and len(frames) == 2 and isinstance(frames[0], np.ndarray)
            and frames[0].ndim == 3):
        rob, ter = frames
        if ter is not None and len(ter) != len(rob):
            raise ValueError(f"robot frames ({len(rob)}) and terrain frames ({len(ter)}) differ in number")
        return [(rob[i], None if ter is None else ter[i]) for i in range(len(rob))]
    out = []
    for f in frames:
        if isinstance(f, np.ndarray) and f.ndim == 2:
            out.append((f, None))
        else:
            r, t = f
            out.append((np.asarray(r, dtype=float), None if t is None else np.asarray(t, dtype=float)))
    if not out:
        raise ValueError("no frames to draw")
    return out


def select_frames(n_total: int, n_frames: int) -> np.ndarray:
    """`n_frames` indices spread evenly over 0..n_total-1, first and last included."""
    if n_total <= 0:
        raise ValueError("no frames to draw")
    n = max(1, min(int(n_frames), n_total))
    return np.unique(np.round(np.linspace(0, n_total - 1, n)).astype(int))


def _y_range(robot_pts: list, terrain, terrain_pts, xlim, pad: float):
    ys = [p[:, 1] for p in robot_pts]
    lo, hi = min(y.min() for y in ys), max(y.max() for y in ys)
    if terrain is not None:
        tp = terrain.positions if terrain_pts is None else terrain_pts
        cx = tp[terrain.cell_corners]
        vis = (cx[:, :, 0].max(axis=1) >= xlim[0]) & (cx[:, :, 0].min(axis=1) <= xlim[1])
        if vis.any():
            lo = min(lo, cx[vis][:, :, 1].min())
            hi = max(hi, cx[vis][:, :, 1].max())
    return lo - pad * 0.5, hi + pad


def timelapse(frames, robot, terrain, out_png, n_frames: int = 15, *, layout: str = "overlay",
              pad: float = 0.3, dpi: int = 200, title: str | None = None, axis: bool = False,
              height: float = 2.0, min_alpha: float = 0.2) -> Path:
    """One image of `n_frames` robot snapshots evenly spaced over `frames`.

    layout 'overlay': all snapshots on one shared track (earlier ones fainter, the last one
    opaque), the terrain drawn at the middle snapshot's deformation; 'side_by_side': one
    panel per snapshot, each centred on the robot with the terrain at that instant.
    `robot` / `terrain` are VoxelObjects (terrain may be None). Writes `out_png` (any
    matplotlib format by its suffix) and returns its path.
    """
    fr = normalise_frames(frames)
    idx = select_frames(len(fr), n_frames)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    if layout == "overlay":
        rob = [fr[i][0] for i in idx]
        xlim = (min(p[:, 0].min() for p in rob) - pad, max(p[:, 0].max() for p in rob) + pad)
        t_pts = fr[idx[len(idx) // 2]][1]
        ylim = _y_range(rob, terrain, t_pts, xlim, pad)
        aspect = (xlim[1] - xlim[0]) / max(ylim[1] - ylim[0], 1e-9)
        fig = new_figure(figsize=(max(2.0, min(40.0, height * aspect)), height + (0.3 if title else 0)), dpi=dpi)
        ax = fig.add_axes((0.01, 0.01, 0.98, 0.98 if not title else 0.86))
        if terrain is not None:
            draw_terrain(ax, terrain, t_pts, xlim)
        alphas = np.linspace(min_alpha, 1.0, len(idx))
        for k, (p, a) in enumerate(zip(rob, alphas)):
            draw_robot(ax, p, robot.cell_corners, robot.cell_type, alpha=float(a), zorder=2 + k)
        _style_world_axes(ax, xlim, ylim, axis)
    elif layout in ("side_by_side", "strip"):
        rob = [fr[i][0] for i in idx]
        width = max(p[:, 0].max() - p[:, 0].min() for p in rob) + 2 * pad
        lims = []
        for p, i in zip(rob, idx):
            cx = 0.5 * (p[:, 0].min() + p[:, 0].max())
            xl = (cx - width / 2, cx + width / 2)
            lims.append((xl, _y_range([p], terrain, fr[i][1], xl, pad)))
        ylo = min(l[1][0] for l in lims)
        yhi = max(l[1][1] for l in lims)
        panel_h = height
        panel_w = panel_h * width / max(yhi - ylo, 1e-9)
        fig = new_figure(figsize=(min(60.0, panel_w * len(idx)), panel_h + (0.3 if title else 0)), dpi=dpi)
        top = 0.98 if not title else 0.86
        for k, (p, i, (xl, _)) in enumerate(zip(rob, idx, lims)):
            ax = fig.add_axes((k / len(idx), 0.01, 1.0 / len(idx), top))
            if terrain is not None:
                draw_terrain(ax, terrain, fr[i][1], xl)
            draw_robot(ax, p, robot.cell_corners, robot.cell_type)
            _style_world_axes(ax, xl, (ylo, yhi), False)
            ax.text(0.03, 0.95, f"{i}", transform=ax.transAxes, fontsize=5, va="top", color="#555555")
    else:
        raise ValueError(f"unknown layout {layout!r}: expected 'overlay' or 'side_by_side'")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.savefig(out, dpi=dpi, facecolor="white")
    return out


def render_frame(robot_points, terrain_points, robot, terrain, xlim, ylim, *, figsize=(6.0, 3.0),
                 dpi: int = 80, text: str | None = None) -> np.ndarray:
    """One frame as an (H, W, 3) uint8 image with the given world window."""
    fig = new_figure(figsize=figsize, dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    if terrain is not None:
        draw_terrain(ax, terrain, terrain_points, xlim)
    draw_robot(ax, robot_points, robot.cell_corners, robot.cell_type)
    _style_world_axes(ax, xlim, ylim, False)
    ax.set_aspect("auto")
    if text:
        ax.text(0.01, 0.97, text, transform=ax.transAxes, fontsize=8, va="top")
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    return img


def animate_gif(frames, robot, terrain, out_gif, *, fps: int = 20, stride: int = 1,
                follow: bool = True, window: float | None = None, figsize=(6.0, 3.0),
                dpi: int = 80, pad: float = 0.3, label: bool = True) -> Path:
    """Animated GIF of every `stride`-th frame (imageio, looping).

    follow=True: a window of fixed width `window` (default: 3 × the robot's initial width
    plus padding, at least 2 units) that tracks the robot's centre; follow=False: a fixed
    window covering the whole trajectory.
    """
    import imageio.v3 as iio

    fr = normalise_frames(frames)
    keep = list(range(0, len(fr), max(1, int(stride))))
    if keep[-1] != len(fr) - 1:
        keep.append(len(fr) - 1)
    fr = [fr[i] for i in keep]
    rob = [f[0] for f in fr]
    aspect = figsize[0] / figsize[1]
    if follow:
        w0 = rob[0][:, 0].max() - rob[0][:, 0].min()
        width = float(window) if window else max(2.0, 3.0 * w0 + 2 * pad)
    else:
        xmin = min(p[:, 0].min() for p in rob) - pad
        xmax = max(p[:, 0].max() for p in rob) + pad
        width = xmax - xmin
    height = width / aspect
    ylo = min(p[:, 1].min() for p in rob)
    if terrain is not None:
        ylo = min(ylo, terrain.positions[:, 1].min())
    ylim = (ylo - pad * 0.5, ylo - pad * 0.5 + height)
    images = []
    for k, (p, t) in enumerate(fr):
        if follow:
            cx = 0.5 * (p[:, 0].min() + p[:, 0].max())
            xlim = (cx - width / 2, cx + width / 2)
        else:
            xlim = (xmin, xmax)
        images.append(render_frame(p, t, robot, terrain, xlim, ylim, figsize=figsize, dpi=dpi,
                                   text=f"frame {keep[k]}" if label else None))
    out = Path(out_gif)
    out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, np.stack(images), extension=".gif", duration=int(round(1000 / max(1, fps))), loop=0)
    return out


# ---------------------------------------------------------------- from a run directory

def robot_object(body, env: str):
    """The VoxelObject of `body` placed at `env`'s start cell (as the simulator builds it)."""
    from ..envs import build_voxel_object, get_world

    return build_voxel_object(np.asarray(body, dtype=np.int64), get_world(env).robot_origin)


GIF_NAME, TIMELAPSE_NAME = "episode.gif", "timelapse.png"


def policy_trajectories(episodes, *, arch: str = "cpu", precision: str = "f64", every: int = 1):
    """The point tracks of PPO policy episodes (`learn.replay.PolicyEpisodes`): their actions
    re-simulated open loop (`evaluation.record_trajectories` with an action array)."""
    from ..evaluation import record_trajectories

    steps = int(episodes.actions.shape[1])
    return record_trajectories(episodes.bodies, episodes.task_id, episodes.actions, None, steps, arch, precision,
                               every=every)


def run_kind(path) -> str:
    """What wrote directory `path`: 'evolution' (tvox evolve / retrain / grid: config.json with an
    env), 'ppo' (tvox ppo), 'landscape' (tvox landscape) or 'unknown'."""
    from ..learn.replay import is_ppo_dir

    path = Path(path)
    if is_ppo_dir(path):
        return "ppo"
    if (path / "landscape.json").exists():
        return "landscape"
    if (path / "config.json").exists():
        return "evolution"
    return "unknown"


KIND_NAMES = {"ppo": "a tvox ppo training directory (PPO on given bodies)",
              "landscape": "a tvox landscape directory (controllers evolved on every body of a box)",
              "evolution": "an evolution run directory", "unknown": "not a run directory"}


def _draw_episode(frames, body, env, png_path: Path, gif_path: Path | None, title: str, n_frames: int,
                  gif_stride: int, layout: str):
    """The timelapse strip (and, with `gif_path`, the GIF) of one episode's frames."""
    from ..envs import get_world

    robot, terrain = robot_object(body, env), get_world(env).terrain
    png = timelapse(frames, robot, terrain, png_path, n_frames=n_frames, layout=layout, title=title)
    g = animate_gif(frames, robot, terrain, gif_path, stride=gif_stride) if gif_path is not None else None
    return png, g


def render_champion(run_dir, out_dir, *, n_frames: int = 15, gif: bool = True, steps: int | None = None,
                    arch: str = "cpu", precision: str = "f64", gif_stride: int = 5,
                    layout: str = "overlay") -> dict:
    """Re-simulate a run's champion and draw its behaviour (what `tvox render` does).

    Writes ``timelapse.png`` (and ``episode.gif`` when `gif`) under `out_dir`, drawing only
    the frames of the episode itself (up to the step it ended at); `steps` defaults to the
    run's own episode length. A PPO controller (`--controller ppo`) plays its trained policy's
    mean action (`learn.replay`). A `tvox ppo` directory is drawn by `render_ppo_run`; a
    landscape directory is refused naming its kind (ValueError). Returns {'timelapse': path,
    'gif': path or None, 'fitness': re-simulated fitness (a PPO policy: its episode return),
    'stored_fitness': the champion's stored fitness, 'files': every file written, 'score':
    'fitness' or 'return'}. Files are
    read through `RunDir` (RunDirError names a missing or damaged one). Needs the Taichi simulator.
    """
    from ..evaluation import record_trajectory
    from ..evo.config import unregistered_task
    from ..evo.storage import RunDir

    kind = run_kind(run_dir)
    if kind == "ppo":
        return render_ppo_run(run_dir, out_dir, n_frames=n_frames, gif=gif, arch=arch, gif_stride=gif_stride,
                              layout=layout)
    if kind == "landscape":
        raise ValueError(f"{run_dir} is {KIND_NAMES[kind]}, which holds no champion episode: tvox landscape "
                         "draws its figures (DIRECTORY/figures); render one of its bodies with tvox evolve or tvox ppo")
    if kind == "unknown":
        runs = RunDir.below(run_dir, RunDir.CHAMPION)
        if runs:  # an experiment folder (tvox evolve --seeds, tvox grid): name the runs inside it
            names = [str(r.path.relative_to(run_dir)) for r in runs]
            shown = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
            raise ValueError(f"{run_dir} holds {len(names)} runs, not one: render one of them ({shown}), "
                             f"e.g. tvox render {runs[0].path}")
    rd, out_dir = RunDir(run_dir), Path(out_dir)
    cfg = rd.read_config()
    champ = rd.read_champion()
    unknown = unregistered_task(cfg)
    if unknown:
        raise ValueError(f"cannot replay {run_dir}: {unknown}")
    controller = cfg.get("controller", "fixed")
    env = cfg.get("env", "walker")
    if controller == "ppo":
        from ..learn.replay import champion_episodes

        episodes = champion_episodes(cfg, champ.body, champ.weights, arch=arch, steps=steps)
        rec = policy_trajectories(episodes, arch=arch, precision=str(cfg.get("precision", precision)))
        n = int(min(episodes.lengths[0], rec.result.steps[0])) + 1
        rob_f, ter_f = rec.robot[0, :, :int(rec.robot_points[0])], rec.world[0]
        fitness = float(episodes.returns[0])
    else:
        weights = None if controller == "fixed" else champ.weights
        steps = int(steps if steps is not None else cfg.get("steps", 500))
        rob_f, ter_f, res = record_trajectory(champ.body, env=env, controller=controller, weights=weights,
                                              steps=steps, arch=arch, precision=precision)
        n = int(res.steps[0]) + 1  # frames after the end of the episode are not meaningful
        fitness = float(res.fitness[0])
    frames = (rob_f[:n], ter_f[:n])
    out_dir.mkdir(parents=True, exist_ok=True)
    what = "return" if controller == "ppo" else "fitness"
    title = f"{cfg.get('env')} {cfg.get('size')} {controller} seed {cfg.get('seed')}: {what} {fitness:.3f}"
    png, g = _draw_episode(frames, champ.body, env, out_dir / TIMELAPSE_NAME, out_dir / GIF_NAME if gif else None,
                           title, n_frames, gif_stride, layout)
    return {"timelapse": png, "gif": g, "fitness": fitness, "stored_fitness": champ.fitness,
            "files": [png] + ([g] if g is not None else []), "score": what}


def render_ppo_run(run_dir, out_dir, *, n_frames: int = 15, gif: bool = True, arch: str = "cpu",
                   gif_stride: int = 5, layout: str = "overlay") -> dict:
    """Every body of a finished `tvox ppo` directory playing its best-evaluated policy: one
    timelapse-{body}.png (and .gif) each under `out_dir`. Returns render_champion's dict for the
    first body, with 'files' listing every file and 'returns' every body's episode return."""
    from ..learn.replay import ppo_dir_episodes, ppo_dir_names

    out_dir = Path(out_dir)
    episodes = ppo_dir_episodes(run_dir, arch=arch)
    rec = policy_trajectories(episodes, arch=arch)
    out_dir.mkdir(parents=True, exist_ok=True)
    names, files, first = ppo_dir_names(run_dir), [], None
    for i, (body, name) in enumerate(zip(episodes.bodies, names)):
        n = int(min(episodes.lengths[i], rec.result.steps[i])) + 1
        frames = (rec.robot[i, :n, :int(rec.robot_points[i])], rec.world[i, :n])
        stem = Path(str(name)).stem or f"body{i}"
        title = f"{episodes.task_id} {stem} (tvox ppo): return {float(episodes.returns[i]):.3f}"
        png, g = _draw_episode(frames, body, episodes.task_id, out_dir / f"timelapse-{stem}.png",
                               out_dir / f"episode-{stem}.gif" if gif else None, title, n_frames, gif_stride, layout)
        files += [png] + ([g] if g is not None else [])
        if first is None:
            first = (png, g)
    return {"timelapse": first[0], "gif": first[1], "fitness": float(episodes.returns[0]), "stored_fitness": None,
            "files": files, "returns": [float(r) for r in episodes.returns], "score": "return"}


__all__ = [
    "MATERIAL_COLORS", "MATERIAL_NAMES", "new_figure", "save_figure", "material_legend_handles", "draw_body",
    "draw_robot", "draw_terrain", "normalise_frames", "select_frames", "timelapse", "render_frame",
    "animate_gif", "robot_object", "render_champion", "render_ppo_run", "policy_trajectories", "run_kind",
    "KIND_NAMES", "GIF_NAME", "TIMELAPSE_NAME",
]
