"""`kernels.launch.PreparedLaunch`: a kernel bound once to its arguments launches as a plain call would."""
import numpy as np
import pytest
import taichi as ti

from taichi_vox.kernels.launch import PreparedLaunch
from taichi_vox.kernels.runtime import ensure_runtime


@pytest.fixture(scope="module")
def scaled_copy():
    ensure_runtime("cpu")

    @ti.kernel
    def kernel(src: ti.types.ndarray(dtype=ti.f64), out: ti.types.ndarray(dtype=ti.types.vector(2, ti.f64)),
               n: ti.i32, factor: ti.f64):
        for i in range(n):
            out[i] = ti.Vector([src[i], -src[i]]) * factor

    return kernel


def test_prepared_launch_binds_ndarrays_host_arrays_and_ints(scaled_copy):
    src = ti.ndarray(dtype=ti.f64, shape=(6,))
    src.from_numpy(np.arange(6.0))
    out = np.zeros((6, 2))
    launch = PreparedLaunch(scaled_copy, (src, out, 4, 2.0))  # only the first 4: the int is bound by value
    launch.launch()
    expected = np.zeros((6, 2))
    expected[:4, 0], expected[:4, 1] = 2.0 * np.arange(4.0), -2.0 * np.arange(4.0)
    np.testing.assert_array_equal(out, expected)
    src.from_numpy(np.arange(6.0) + 10.0)  # the same device array, new contents: seen by the next launch
    launch.launch()
    np.testing.assert_array_equal(out[:4, 0], 2.0 * (np.arange(4.0) + 10.0))


def test_prepared_launch_refuses_a_real_for_an_int_parameter(scaled_copy):
    src = ti.ndarray(dtype=ti.f64, shape=(2,))
    with pytest.raises(TypeError, match="argument n"):
        PreparedLaunch(scaled_copy, (src, np.zeros((2, 2)), 2.0, 2.0))
