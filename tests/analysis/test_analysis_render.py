"""Robot drawing, timelapse strip and GIF from a toy robot (no simulation)."""
import imageio.v3 as iio
import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from taichi_vox.analysis import render as R
from taichi_vox.envs import build_voxel_object, get_world

BODY = np.array([[4, 0, 4], [3, 1, 3], [2, 3, 2]])


def toy_frames(robot, terrain, T=30):
    frames = []
    for t in range(T):
        p = robot.positions.copy()
        p[:, 0] += 0.03 * t
        p[:, 1] += 0.02 * np.sin(t / 3.0) * (p[:, 1] - p[:, 1].min())
        frames.append((p, terrain.positions.copy()))
    return frames


@pytest.mark.parametrize("env", ["walker", "bridge"])
def test_timelapse_and_gif(env, tmp_path):
    world = get_world(env)
    robot = build_voxel_object(BODY, world.robot_origin)
    frames = toy_frames(robot, world.terrain)
    png = R.timelapse(frames, robot, world.terrain, tmp_path / "tl.png", n_frames=15, title=env)
    assert png.exists() and png.stat().st_size > 2000
    img = iio.imread(png)
    assert img.shape[1] > img.shape[0]  # a horizontal strip
    assert (img[..., :3] < 250).any()  # something drawn
    sbs = R.timelapse(frames, robot, world.terrain, tmp_path / "sbs.png", n_frames=5, layout="side_by_side")
    assert sbs.stat().st_size > 2000
    gif = R.animate_gif(frames, robot, world.terrain, tmp_path / "a.gif", stride=4, dpi=40)
    assert gif.stat().st_size > 1000
    stack = iio.imread(gif)
    assert stack.shape[0] == len(range(0, 30, 4)) + 1  # every 4th frame plus the last
    still = R.animate_gif(frames, robot, None, tmp_path / "b.gif", stride=10, follow=False, dpi=40)
    assert iio.imread(still).shape[0] == 4


def test_frames_as_stacked_arrays(tmp_path):
    world = get_world("walker")
    robot = build_voxel_object(BODY, world.robot_origin)
    frames = toy_frames(robot, world.terrain, T=10)
    rob = np.stack([f[0] for f in frames])
    ter = np.stack([f[1] for f in frames])
    assert len(R.normalise_frames((rob, ter))) == 10
    assert R.normalise_frames(rob)[0][1] is None
    out = R.timelapse((rob, ter), robot, world.terrain, tmp_path / "x.png", n_frames=15)
    assert out.stat().st_size > 1000
    with pytest.raises(ValueError):
        R.timelapse([], robot, world.terrain, tmp_path / "y.png")
    with pytest.raises(ValueError, match="layout"):
        R.timelapse(frames, robot, world.terrain, tmp_path / "z.png", layout="spiral")


def test_select_frames():
    assert R.select_frames(501, 15).tolist()[0] == 0 and R.select_frames(501, 15).tolist()[-1] == 500
    assert len(R.select_frames(501, 15)) == 15
    assert R.select_frames(4, 15).tolist() == [0, 1, 2, 3]


def test_draw_robot_and_body():
    robot = build_voxel_object(BODY, (0, 1))
    fig = R.new_figure()
    ax = fig.add_subplot(111)
    coll = R.draw_robot(ax, robot.positions, robot.cell_corners, robot.cell_type)
    assert isinstance(coll, PolyCollection)
    assert len(coll.get_paths()) == int((BODY != 0).sum())
    faces = {tuple(np.round(c[:3], 3)) for c in coll.get_facecolors()}
    assert len(faces) == 4  # rigid, soft, H, V
    R.draw_body(fig.add_subplot(122), BODY)
    fig.canvas.draw()


@pytest.mark.slow
def test_render_champion_from_run_dir(tmp_path):
    """End to end with the real simulator (short episode): re-simulated fitness matches evaluate."""
    import torch

    import taichi_vox as tv
    from taichi_vox.evo.storage import Champion, RunDir

    body = [[0, 0, 0], [4, 0, 4], [3, 3, 3]]
    run = RunDir(tmp_path / "run")
    run.write_config({"env": "walker", "size": 3, "controller": "fixed", "seed": 1, "mode": "coopt", "steps": 20})
    run.write_champion(Champion(np.asarray(body), torch.zeros(0, dtype=torch.float64), 1.0, 0, 0), {"seed": 1})
    out = R.render_champion(run.path, tmp_path / "out", n_frames=5, gif_stride=4)
    assert out["gif"].name == R.GIF_NAME and out["timelapse"].name == R.TIMELAPSE_NAME
    assert out["timelapse"].stat().st_size > 1000 and out["gif"].stat().st_size > 1000
    ref = tv.evaluate([np.asarray(body)], env="walker", controller="fixed", steps=20, arch="cpu")
    assert out["fitness"] == pytest.approx(float(ref.fitness[0]), abs=1e-9)
    assert out["stored_fitness"] == 1.0
