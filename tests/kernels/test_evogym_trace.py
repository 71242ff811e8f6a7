"""Short-horizon regression against recorded EvoGym 2.0.0 traces (no EvoGym needed).

The references in tests/data/evogym_trace_{walker,bridge}.npz were written by
``python bench/parity_evogym.py --record-traces``: one body per world driven open loop by seeded
random target length multipliers in [0.6, 1.6], with EvoGym's COM and all robot point positions
(simulation units) at reset and after each of the first 20 env steps. Over that horizon the
dynamics are not yet chaotic, so a faithful port agrees to round-off.
"""
from pathlib import Path

import numpy as np
import pytest

import taichi_vox as tv
from taichi_vox.evaluation import record_trajectory

DATA = Path(__file__).resolve().parents[1] / "data"
WORLDS = ("walker", "bridge")
COM_TOL = 1e-9
POINT_TOL = 1e-9


def load_trace(world):
    path = DATA / f"evogym_trace_{world}.npz"
    if not path.exists():
        pytest.fail(f"missing {path}; regenerate with `python bench/parity_evogym.py --record-traces`")
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("world", WORLDS)
def test_trace_file_is_consistent(world):
    ref = load_trace(world)
    steps = int(ref["steps"])
    n_act = int(np.isin(ref["body"], (3, 4)).sum())
    assert str(ref["env"]) == world
    assert ref["actions"].shape == (steps, n_act)
    assert ref["com"].shape == (steps + 1, 2)
    assert ref["points"].shape[:2] == (steps + 1, 2)
    assert np.all(np.isfinite(ref["com"])) and np.all(np.isfinite(ref["points"]))
    np.testing.assert_allclose(ref["points"].mean(axis=2), ref["com"], rtol=0, atol=1e-14)


@pytest.mark.parametrize("world", WORLDS)
def test_com_matches_evogym(world):
    ref = load_trace(world)
    steps = int(ref["steps"])
    res = tv.evaluate([ref["body"]], env=world, controller=ref["actions"][None], steps=steps,
                      arch="cpu", precision="f64", record_com=True)
    assert res.steps[0] == steps
    assert not res.unstable[0] and not res.reached_goal[0]
    err = np.abs(res.com[0] - ref["com"]).max(axis=1)
    bad = np.nonzero(err > COM_TOL)[0]
    assert len(bad) == 0, (
        f"{world}: COM differs from EvoGym from env step {bad[0]} on "
        f"(|d| = {err[bad[0]]:.3e}; max {err.max():.3e} at step {err.argmax()})"
    )
    np.testing.assert_allclose(res.dx[0], ref["com"][-1, 0] - ref["com"][0, 0], rtol=0, atol=COM_TOL)


@pytest.mark.parametrize("world", WORLDS)
def test_points_match_evogym(world):
    ref = load_trace(world)
    steps = int(ref["steps"])
    robot_frames, _, _ = record_trajectory(ref["body"], world, ref["actions"][None], steps=steps, arch="cpu")
    pts = robot_frames.transpose(0, 2, 1)  # (steps + 1, 2, n_points) as recorded
    assert pts.shape == ref["points"].shape, "point count/order differs from EvoGym"
    err = np.abs(pts - ref["points"]).max(axis=(1, 2))
    bad = np.nonzero(err > POINT_TOL)[0]
    assert len(bad) == 0, (
        f"{world}: robot points differ from EvoGym from env step {bad[0]} on "
        f"(|d| = {err[bad[0]]:.3e}; max {err.max():.3e})"
    )
