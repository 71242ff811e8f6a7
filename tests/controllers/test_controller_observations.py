"""Reference observations on a small hand-made body (physics spec section 8)."""
import numpy as np
import pytest
import torch

from taichi_vox.controllers import (
    actuator_neighbourhoods,
    corner_table,
    get_controller,
    global_action_indices,
    global_observations,
    modular_observations,
    quad_volume,
)
from taichi_vox.envs.voxel_object import build_voxel_object

# 2x3 body: H actuator top-left, soft top-right, then rigid, V, V.
BODY = np.array([[3, 0, 2], [1, 4, 4]])


def _cell(code, volume=0.0, vx=0.0, vy=0.0):
    return [1.0 if k == code else 0.0 for k in range(5)] + [volume, vx, vy]


def _expected(codes, s, v=(0.0, 0.0)):
    """Concatenate 8-feature blocks; code 0 (empty or padding) has zero velocity."""
    out = []
    for c in codes:
        out += _cell(c, 0.0, *(v if c else (0.0, 0.0)))
    return np.array(out + [s])


@pytest.fixture
def obj():
    return build_voxel_object(BODY, origin=(3, 1))


def test_corner_table(obj):
    t = corner_table(obj)
    assert t.shape == (2, 3, 4)
    assert (t[0, 1] == -1).all()
    for i, (r, c) in enumerate(obj.cell_rc):
        assert (t[r, c] == obj.cell_corners[i]).all()
    big = corner_table(obj, (3, 4))
    assert (big[1:, :3] == t).all() and (big[0] == -1).all() and (big[:, 3] == -1).all()
    with pytest.raises(ValueError):
        corner_table(obj, (1, 3))


def test_actuator_order_matches_voxel_object(obj):
    nb = actuator_neighbourhoods(BODY)
    centres = nb[:, 4]
    rc = obj.cell_rc[obj.actuator_cells]
    assert centres.tolist() == (rc[:, 0] * 3 + rc[:, 1]).tolist() == [0, 4, 5]
    assert nb[0].tolist() == [-1, -1, -1, -1, 0, 1, -1, 3, 4]


@pytest.mark.parametrize("s,v", [(0.0, (0.0, 0.0)), (1.0, (0.5, -0.2))])
def test_modular_at_reset(obj, s, v):
    vel = np.tile(np.array(v), (obj.n_points, 1))
    obs = modular_observations(BODY, corner_table(obj), obj.positions, vel, s)
    assert obs.shape == (3, 73)
    expected = np.stack([
        _expected([0, 0, 0, 0, 3, 0, 0, 1, 4], s, v),  # H at (0,0)
        _expected([3, 0, 2, 1, 4, 4, 0, 0, 0], s, v),  # V at (1,1)
        _expected([0, 2, 0, 4, 4, 0, 0, 0, 0], s, v),  # V at (1,2)
    ])
    np.testing.assert_allclose(obs, expected, rtol=0, atol=1e-12)


def test_global_at_reset_with_padding(obj):
    obs = global_observations(BODY, corner_table(obj), obj.positions, np.zeros((obj.n_points, 2)), 0.0)
    np.testing.assert_allclose(obs, _expected([3, 0, 2, 1, 4, 4], 0.0), atol=1e-12)
    padded_codes = [0, 0, 0, 0, 3, 0, 2, 0, 1, 4, 4, 0]  # body bottom-left in 3x4
    for table in (corner_table(obj), corner_table(obj, (3, 4))):
        obs = global_observations(BODY, table, obj.positions, np.zeros((obj.n_points, 2)), 1.0, (3, 4))
        assert obs.shape == (8 * 12 + 1,)
        np.testing.assert_allclose(obs, _expected(padded_codes, 1.0), atol=1e-12)
    assert global_action_indices(BODY, (3, 4)).tolist() == [4, 9, 10]
    assert global_action_indices(BODY).tolist() == [0, 4, 5]
    with pytest.raises(ValueError):
        global_observations(BODY, corner_table(obj), obj.positions, obj.positions, 0.0, (1, 3))


def test_global_network_runs_on_observation(obj):
    spec = get_controller("global", grid_shape=(3, 4))
    obs = global_observations(BODY, corner_table(obj), obj.positions, np.zeros((obj.n_points, 2)), 0.0, (3, 4))
    w = spec.init_weights(2, torch.Generator().manual_seed(0))
    out = spec.offsets(w, torch.from_numpy(obs)[None, None].expand(2, 1, -1))
    assert out.shape == (2, 1, 12)
    act = out[:, 0, global_action_indices(BODY, (3, 4))]
    assert act.shape == (2, 3)


def test_deformed_quad_volume(obj):
    # TL, TR, BR, BL: BR pushed out by one voxel in x -> trapezoid area 0.015
    quad = np.array([[0.0, 0.1], [0.1, 0.1], [0.2, 0.0], [0.0, 0.0]])
    assert quad_volume(quad) == pytest.approx(0.5)
    assert quad_volume(quad * [1.3, 1.0]) == pytest.approx(0.015 * 1.3 / 0.01 - 1)
    # deform the soft cell (0,2) of the real object: move its TR corner up by 0.05
    pos = obj.positions.copy()
    table = corner_table(obj)
    tl, tr, br, bl = table[0, 2]
    pos[tr, 1] += 0.05
    # quad TR, TL, BL, BR; shoelace by hand: square + triangle (0.1 * 0.05 / 2)
    obs = modular_observations(BODY, table, pos, np.zeros_like(pos), 0.0)
    vol = obs[2, 8 + 5]  # V at (1,2): block entry (-1, 0) is the soft cell
    assert vol == pytest.approx((0.01 + 0.0025) / 0.01 - 1)
    g = global_observations(BODY, table, pos, np.zeros_like(pos), 0.0)
    assert g[2 * 8 + 5] == pytest.approx(0.25)


def test_velocity_is_corner_mean(obj):
    table = corner_table(obj)
    vel = np.zeros((obj.n_points, 2))
    vel[table[1, 1][0]] = [0.4, 0.8]  # TL of (1,1) is also BR of (0,0)
    g = global_observations(BODY, table, obj.positions, vel, 0.0).reshape(-1)[:-1].reshape(2, 3, 8)
    assert g[1, 1, 6:].tolist() == pytest.approx([0.1, 0.2])
    assert g[0, 0, 6:].tolist() == pytest.approx([0.1, 0.2])  # same physical point
    assert g[0, 1, 5:].tolist() == [0.0, 0.0, 0.0]


def test_bad_inputs(obj):
    with pytest.raises(ValueError):
        modular_observations(np.array([[5, 3]]), -np.ones((1, 2, 4)), obj.positions, obj.positions, 0.0)
    with pytest.raises(ValueError):
        modular_observations(BODY, corner_table(obj)[:1], obj.positions, obj.positions, 0.0)
