"""The in-kernel controllers against their torch reference and the numpy observation builders."""
import numpy as np
import pytest
import torch

import taichi_vox as tv
from taichi_vox.controllers import (
    corner_table, get_controller, global_action_indices, global_observations, modular_observations,
)
from taichi_vox.envs import build_voxel_object, get_world

BODIES = [
    np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]),
    np.array([[1, 3, 2], [4, 0, 3], [3, 1, 4]]),
    np.array([[4, 4], [3, 1]]),
    np.array([[0, 4, 0, 0], [3, 3, 2, 4]]),
]
GRID = (5, 5)  # the batch's largest shape: the global controller's grid


def reference_multipliers(name, spec, weights, res, i):
    n_act = int(np.isfinite(res.actions[i, 0]).sum())
    obs = torch.as_tensor(res.observations[i])
    if name == "modular":
        off = spec.reference_offsets(weights[i:i + 1], obs[:, :n_act].reshape(1, -1, spec.n_inputs))
        off = off.reshape(-1, n_act)
    else:
        off = spec.reference_offsets(weights[i:i + 1], obs[None, :, 0])[0]
        off = off[:, global_action_indices(BODIES[i], GRID)]
    return (1 + off).clamp(0.6, 1.6).numpy(), n_act


@pytest.mark.parametrize("name", ["modular", "global"])
@pytest.mark.parametrize("env", ["walker", "bridge"])
def test_in_kernel_actions_equal_torch_reference(name, env):
    spec = get_controller(name, grid_shape=GRID)
    weights = spec.init_weights(len(BODIES), torch.Generator().manual_seed(7)) * 3.0
    res = tv.evaluate(BODIES, env=env, controller=name, weights=weights, steps=40, arch="cpu",
                      record_decisions=True)
    assert res.actions.shape[:2] == (len(BODIES), 8)
    for i in range(len(BODIES)):
        ref, n_act = reference_multipliers(name, spec, weights, res, i)
        assert n_act == int(np.isin(BODIES[i], (3, 4)).sum())
        np.testing.assert_allclose(res.actions[i, :, :n_act], ref, rtol=0, atol=1e-12)
        assert np.ptp(res.actions[i, :, :n_act]) > 1e-3  # the network is not saturated flat


def test_observations_at_reset_equal_numpy_builders_and_hand_values():
    world = get_world("walker")
    spec = get_controller("modular")
    weights = spec.init_weights(len(BODIES), torch.Generator().manual_seed(1))
    res = tv.evaluate(BODIES, env="walker", controller="modular", weights=weights, steps=1,
                      arch="cpu", record_decisions=True)
    for i, body in enumerate(BODIES):
        obj = build_voxel_object(body, world.robot_origin)
        ref = modular_observations(body, corner_table(obj), obj.positions, np.zeros_like(obj.positions), 0.0)
        n_act = len(ref)
        np.testing.assert_allclose(res.observations[i, 0, :n_act], ref, atol=1e-12)
    # hand-computed: body 2 = [[4, 4], [3, 1]]; its first actuator is the V cell at (0, 0)
    obs = res.observations[2, 0, 0]
    empty = [1, 0, 0, 0, 0, 0, 0, 0]
    expected = (empty * 4 + [0, 0, 0, 0, 1, 0, 0, 0] + [0, 0, 0, 0, 1, 0, 0, 0]
                + empty + [0, 0, 0, 1, 0, 0, 0, 0] + [0, 1, 0, 0, 0, 0, 0, 0] + [0.0])
    np.testing.assert_allclose(obs, expected, atol=1e-12)


def test_global_observations_match_numpy_builder_mid_episode():
    world = get_world("walker")
    spec = get_controller("global", grid_shape=GRID)
    weights = spec.init_weights(len(BODIES), torch.Generator().manual_seed(2)) * 4.0
    res = tv.evaluate(BODIES, env="walker", controller="global", weights=weights, steps=1,
                      arch="cpu", record_decisions=True)
    for i, body in enumerate(BODIES):
        obj = build_voxel_object(body, world.robot_origin)
        table = corner_table(obj, GRID)
        padded = np.zeros(GRID, dtype=int)
        padded[GRID[0] - body.shape[0]:, :body.shape[1]] = body
        ref = global_observations(padded, table, obj.positions, np.zeros_like(obj.positions), 0.0)
        np.testing.assert_allclose(res.observations[i, 0, 0], ref, atol=1e-12)


def test_time_signal_alternates_and_fixed_controller_records():
    res = tv.evaluate(BODIES[:2], env="walker", controller="fixed", steps=20, arch="cpu",
                      record_decisions=True)
    np.testing.assert_array_equal(res.actions[0, :, 0], [0.6, 1.6, 0.6, 1.6])
    spec = get_controller("modular")
    w = spec.init_weights(2, torch.Generator().manual_seed(3))
    res = tv.evaluate(BODIES[:2], env="walker", controller="modular", weights=w, steps=20,
                      arch="cpu", record_decisions=True)
    np.testing.assert_array_equal(res.observations[0, :, 0, -1], [0, 1, 0, 1])


def test_float32_weights_and_float32_precision():
    spec = get_controller("modular")
    w = spec.init_weights(2, torch.Generator().manual_seed(4), dtype=torch.float32)
    r64 = tv.evaluate(BODIES[:2], controller="modular", weights=w, steps=10, arch="cpu")
    r32 = tv.evaluate(BODIES[:2], controller="modular", weights=w, steps=10, arch="cpu", precision="f32")
    np.testing.assert_allclose(r32.fitness, r64.fitness, atol=0.02)  # f32 drifts: stiff springs


def test_weight_shape_errors_name_the_expected_shape():
    spec = get_controller("modular")
    with pytest.raises(ValueError, match=r"must have shape \(2, 2401\)"):
        tv.evaluate(BODIES[:2], controller="modular", weights=torch.zeros(2, 100), steps=5, arch="cpu")
    with pytest.raises(ValueError, match=r"needs weights of shape \(2, 2401\)"):
        tv.evaluate(BODIES[:2], controller="modular", steps=5, arch="cpu")
    with pytest.raises(ValueError, match=r"must have shape \(1, 7289\)"):
        tv.evaluate(BODIES[:1], controller="global", weights=spec.init_weights(1, torch.Generator()),
                    steps=5, arch="cpu")
    with pytest.raises(ValueError, match="unknown controller 'brain'"):
        tv.evaluate(BODIES[:1], controller="brain", steps=5, arch="cpu")
    with pytest.raises(ValueError, match="takes no weights"):
        tv.evaluate(BODIES[:1], controller="fixed", weights=torch.zeros(1, 5), steps=5, arch="cpu")
