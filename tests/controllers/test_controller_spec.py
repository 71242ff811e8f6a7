"""Controller specs, weight init and the flat-layout torch forward."""
import math

import pytest
import torch

from taichi_vox.controllers import (
    fixed_offset,
    get_controller,
    mlp_forward,
    offset_to_multiplier,
    output_offset,
    time_signal,
)


def _global_params(h, w):
    hw = h * w
    return (8 * hw + 1) * 32 + 32 + 32 * hw + hw


def test_modular_counts():
    s = get_controller("modular")
    assert (s.n_inputs, s.n_hidden, s.n_outputs, s.n_params) == (73, 32, 1, 2401)
    assert s.grid_shape is None and s.learnable


@pytest.mark.parametrize("shape", [(5, 5), (7, 7), (3, 4)])
def test_global_counts(shape):
    s = get_controller("global", grid_shape=shape)
    hw = shape[0] * shape[1]
    assert s.grid_shape == shape
    assert (s.n_inputs, s.n_outputs) == (8 * hw + 1, hw)
    assert s.n_params == _global_params(*shape)
    mod = s.reference_module()
    assert sum(p.numel() for p in mod.parameters()) == s.n_params


def test_fixed():
    s = get_controller("fixed", grid_shape=(5, 5))
    assert s.n_params == 0 and not s.learnable
    assert [fixed_offset(time_signal(k)) for k in range(4)] == pytest.approx([-0.4, 0.6, -0.4, 0.6])
    assert offset_to_multiplier(fixed_offset(0.0)) == pytest.approx(0.6)
    assert offset_to_multiplier(fixed_offset(1.0)) == pytest.approx(1.6)
    with pytest.raises(ValueError):
        s.reference_module()


def test_time_signal_and_heads():
    assert [time_signal(k) for k in range(5)] == [0.0, 1.0, 0.0, 1.0, 0.0]
    off = output_offset(torch.tensor([-50.0, 0.0, 50.0], dtype=torch.float64))
    assert off.tolist() == pytest.approx([-0.4, 0.1, 0.6])
    m = offset_to_multiplier(torch.tensor([-0.9, 0.0, 0.9]))
    assert m.tolist() == pytest.approx([0.6, 1.0, 1.6])
    assert offset_to_multiplier(0.2) == pytest.approx(1.2)


def test_bad_names_and_shapes():
    with pytest.raises(ValueError, match="fixed, modular, global"):
        get_controller("centralized")
    with pytest.raises(ValueError):
        get_controller("global")
    for bad in [(0, 5), (5,), (5, -1), "ab", (2.5, 3), (1, 2, 3)]:
        with pytest.raises(ValueError):
            get_controller("global", grid_shape=bad)


@pytest.mark.parametrize("name,shape", [("modular", None), ("global", (3, 4))])
def test_init_bounds_stats_determinism(name, shape):
    s = get_controller(name, grid_shape=shape)
    w = s.init_weights(300, torch.Generator().manual_seed(7))
    assert w.shape == (300, s.n_params) and w.dtype == torch.float64
    h, i, o = s.n_hidden, s.n_inputs, s.n_outputs
    segments = [(h * i, i), (h, i), (o * h, h), (o, h)]
    start = 0
    for size, fan_in in segments:
        seg = w[:, start : start + size]
        bound = 1.0 / math.sqrt(fan_in)
        assert seg.abs().max() <= bound
        assert seg.abs().max() > 0.95 * bound  # fills the interval
        assert abs(seg.mean().item()) < 0.1 * bound
        assert seg.std().item() == pytest.approx(bound / math.sqrt(3), rel=0.1)
        start += size
    again = s.init_weights(300, torch.Generator().manual_seed(7))
    assert torch.equal(w, again)
    other = s.init_weights(300, torch.Generator().manual_seed(8))
    assert not torch.equal(w, other)
    w32 = s.init_weights(2, torch.Generator().manual_seed(7), dtype=torch.float32)
    assert w32.dtype == torch.float32 and w32.shape == (2, s.n_params)
    assert s.init_weights(0, torch.Generator()).shape == (0, s.n_params)


def test_init_matches_torch_default_bounds():
    """nn.Linear's own init reaches the same bound 1/sqrt(fan_in) for weights and biases."""
    torch.manual_seed(0)
    lin = torch.nn.Linear(73, 32)
    b = 1 / math.sqrt(73)
    assert lin.weight.abs().max() <= b and lin.weight.abs().max() > 0.95 * b
    assert lin.bias.abs().max() <= b


@pytest.mark.parametrize("name,shape", [("modular", None), ("global", (2, 3))])
def test_layout_matches_sequential(name, shape):
    s = get_controller(name, grid_shape=shape)
    g = torch.Generator().manual_seed(1)
    w = s.init_weights(4, g) * 3.0  # larger weights so ReLUs switch
    obs = torch.randn(4, 6, s.n_inputs, generator=g, dtype=torch.float64)
    fast = s.offsets(w, obs)
    ref = s.reference_offsets(w, obs)
    assert fast.shape == (4, 6, s.n_outputs)
    torch.testing.assert_close(fast, ref, rtol=0, atol=1e-12)
    assert torch.equal(mlp_forward(w, obs), s.forward(w, obs))  # n_outputs inferred from P
    assert ((fast > -0.4) & (fast < 0.6)).all()
    # the flat layout: W1 row-major, b1, W2 row-major, b2
    mod = s.load_row(s.reference_module(), w[0])
    h, i, o = s.n_hidden, s.n_inputs, s.n_outputs
    assert torch.equal(mod[0].weight, w[0, : h * i].view(h, i))
    assert torch.equal(mod[0].bias, w[0, h * i : h * i + h])
    assert torch.equal(mod[2].weight, w[0, h * i + h : h * i + h + o * h].view(o, h))
    assert torch.equal(mod[2].bias, w[0, -o:])


def test_forward_shape_errors():
    s = get_controller("modular")
    w = torch.zeros(2, s.n_params, dtype=torch.float64)
    with pytest.raises(ValueError):
        s.forward(w, torch.zeros(2, 3, 72, dtype=torch.float64))
    with pytest.raises(ValueError):
        s.forward(w, torch.zeros(3, 3, 73, dtype=torch.float64))
    with pytest.raises(ValueError):
        mlp_forward(torch.zeros(2, 2400, dtype=torch.float64), torch.zeros(2, 3, 73))
    with pytest.raises(ValueError):
        s.load_row(s.reference_module(), torch.zeros(5))
