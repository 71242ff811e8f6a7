"""The kernel's exp, tanh, atan2 and acos (kernels/ieee_math.py) against mpmath, in f64 and f32.

They replace Taichi's own, which follow the host CPU's maths library (and do not exist for
f64 on Vulkan): within 2 ulp of the exact value, and the special values C gives."""
from functools import lru_cache

import mpmath
import numpy as np
import pytest
import taichi as ti

from taichi_vox.kernels.ieee_math import build_ieee_math
from taichi_vox.kernels.runtime import compiled_cache, ensure_runtime

FUNCS = ("exp", "tanh", "atan2", "acos")


@compiled_cache
@lru_cache(maxsize=None)
def _kernel(precision: str):
    real = ti.f64 if precision == "f64" else ti.f32
    fm = build_ieee_math(real)

    @ti.kernel
    def evaluate(x: ti.types.ndarray(dtype=real), y: ti.types.ndarray(dtype=real), out: ti.types.ndarray(dtype=real)):
        for i in range(x.shape[0]):
            out[0, i] = fm.exp(x[i])
            out[1, i] = fm.tanh(x[i])
            out[2, i] = fm.atan2(y[i], x[i])
            out[3, i] = fm.acos(ti.min(ti.max(x[i], real(-1.0)), real(1.0)))

    return evaluate


def run(precision, x, y):
    ensure_runtime("cpu")
    dt = np.float64 if precision == "f64" else np.float32
    x, y = np.asarray(x, dt), np.asarray(y, dt)
    out = np.zeros((4, len(x)), dt)
    _kernel(precision)(x, y, out)
    return dict(zip(FUNCS, out))


def ulp_error(got, exact, dt):
    """|got - exact| in units of the spacing at the exact value (exact from mpmath)."""
    spacing = np.spacing(np.abs(np.asarray(exact, dtype=dt))).astype(np.float64)
    spacing = np.maximum(spacing, np.finfo(dt).smallest_subnormal)
    return np.abs(np.asarray(got, np.float64) - np.asarray(exact, np.float64)) / spacing


def exact(name, x, y):
    mpmath.mp.prec = 120
    f = {"exp": lambda a, b: mpmath.exp(a), "tanh": lambda a, b: mpmath.tanh(a),
         "atan2": lambda a, b: mpmath.atan2(b, a), "acos": lambda a, b: mpmath.acos(min(max(a, -1), 1))}[name]
    return np.array([float(f(mpmath.mpf(float(a)), mpmath.mpf(float(b)))) for a, b in zip(x, y)])


@pytest.mark.parametrize("precision,bound", [("f64", 2.0), ("f32", 2.0)])
def test_within_two_ulp_of_mpmath(precision, bound):
    rng = np.random.default_rng(7)
    dt = np.float64 if precision == "f64" else np.float32
    x = np.concatenate([rng.uniform(-1, 1, 1500), rng.uniform(-30, 30, 1500), 10.0 ** rng.uniform(-12, 1, 500),
                        -(10.0 ** rng.uniform(-12, 1, 500))]).astype(dt)
    y = np.concatenate([rng.normal(size=3000), 10.0 ** rng.uniform(-12, 3, 1000)]).astype(dt)
    got = run(precision, x, y)
    for name in FUNCS:
        err = ulp_error(got[name], exact(name, x, y), dt)
        finite = np.isfinite(exact(name, x, y))
        assert err[finite].max() <= bound, (name, precision, err.max(), x[np.argmax(err)])


def test_special_values_f64():
    x = np.array([0.0, -0.0, 1000.0, -1000.0, 709.7, -745.0, np.nan, 25.0, -25.0, 1.0, -1.0])
    y = np.array([0.0, 1.0, 0.0, -1.0, 1.0, -1.0, 1.0, 3.0, 0.0, 0.0, 0.0])
    got = run("f64", x, y)
    assert got["exp"][0] == 1.0 and got["exp"][2] == np.inf and got["exp"][3] == 0.0
    assert np.isfinite(got["exp"][4]) and got["exp"][4] > 1e308 and 0 <= got["exp"][5] < 1e-320  # subnormal or flushed to zero
    assert np.isnan(got["exp"][6]) and np.isnan(got["tanh"][6])
    assert got["tanh"][7] == 1.0 and got["tanh"][8] == -1.0 and got["tanh"][0] == 0.0
    assert got["atan2"][0] == 0.0 and got["atan2"][8] == np.float64(np.pi)
    assert got["acos"][9] == 0.0 and got["acos"][10] == np.float64(np.pi)


def test_same_bits_as_the_libm_where_it_is_exact():
    """Where the result is exactly representable the implementation must hit it."""
    got = run("f64", [0.0, 1.0, -1.0], [1.0, 1.0, 0.0])
    assert got["atan2"][1] == np.float64(np.pi / 4) and got["atan2"][0] == np.float64(np.pi / 2)
