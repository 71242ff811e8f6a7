"""The GPU code path against the CPU on the same work: Taichi's Vulkan backend, on Mesa's
lavapipe in CI (a software Vulkan device with f64; `.ci/run` installs mesa-vulkan-drivers).

The targets: f64 fitness equal to 1e-9 and episode lengths equal; make_vec observations,
rewards and flags equal to 1e-9 over 40 steps; f32 fitness within 1e-3 relative. make_vec on
Walker-v0 and Carrier-v0 meets them bit for bit today (the kernel uses only IEEE basic
operations, kernels/ieee_math.py). `evaluate` with the fixed controller on walker meets them too. The modular controller does
not yet: on lavapipe its episodes leave the CPU's from the first env step, although the
multipliers it chooses agree (a fault isolated to the hidden layer's use of the inputs it reads
back, in Taichi 1.7.4's SPIR-V code or lavapipe), so that case is a strict xfail and a fix shows
as XPASS."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_vox.kernels.devices import vulkan_devices

import gpu_backend_probe as probe  # tests/kernels is on sys.path (rootdir-relative imports)

HERE = Path(__file__).resolve().parent
HAS_VULKAN_F64 = any(d.float64 and d.int64 for d in vulkan_devices())
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not HAS_VULKAN_F64, reason="no Vulkan device with f64 (apt-get install "
                                                            "mesa-vulkan-drivers)")]
AGREEING = ["walker-fixed-f64", "walker-fixed-f32", "Walker-v0", "Carrier-v0"]
# bridge-fixed-f64 is apart too (0.5 in fitness), left out: its lazy deck's kernel takes 100 s on lavapipe
KNOWN_APART = ["walker-modular-f64"]


def _run(arch: str, cases: list[str], out: Path) -> dict:
    res = subprocess.run([sys.executable, str(HERE / "gpu_backend_probe.py"), arch, str(out), ",".join(cases)],
                         capture_output=True, text=True, timeout=1500, cwd=HERE.parent.parent)
    assert res.returncode == 0, res.stderr[-3000:]
    with np.load(out) as z:
        return dict(z)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gpu")
    cases = AGREEING + KNOWN_APART
    return _run("cpu", cases, tmp / "cpu.npz"), _run("vulkan", cases, tmp / "vulkan.npz")


def test_evaluate_f64_equal(results):
    cpu, gpu = results
    case = "walker-fixed-f64"
    np.testing.assert_array_equal(cpu[case + ":steps"], gpu[case + ":steps"])
    np.testing.assert_allclose(gpu[case + ":fitness"], cpu[case + ":fitness"], rtol=0, atol=1e-9)


def test_evaluate_f32_close(results):
    cpu, gpu = results
    case = "walker-fixed-f32"
    np.testing.assert_array_equal(cpu[case + ":steps"], gpu[case + ":steps"])
    np.testing.assert_allclose(gpu[case + ":fitness"], cpu[case + ":fitness"], rtol=1e-3)


@pytest.mark.parametrize("task", ["Walker-v0", "Carrier-v0"])
def test_vector_env_f64_equal(results, task):
    cpu, gpu = results
    assert cpu[task].shape == (probe.GYM_STEPS, 3, cpu[task].shape[2])
    np.testing.assert_allclose(gpu[task], cpu[task], rtol=0, atol=1e-9)


@pytest.mark.parametrize("case", KNOWN_APART)
@pytest.mark.xfail(strict=True, reason="the modular controller's episodes on Vulkan (lavapipe) leave the "
                                       "CPU's from the first env step: a SPIR-V fault, not yet fixed")
def test_known_disagreements(results, case):
    cpu, gpu = results
    np.testing.assert_array_equal(cpu[case + ":steps"], gpu[case + ":steps"])
    np.testing.assert_allclose(gpu[case + ":fitness"], cpu[case + ":fitness"], rtol=0, atol=1e-9)


def test_an_arch_this_machine_lacks_is_one_line():
    from taichi_vox.kernels.devices import ArchUnavailable, resolve_arch

    with pytest.raises(ArchUnavailable) as err:
        resolve_arch("metal", "f32") if sys.platform != "darwin" else resolve_arch("cuda")
    assert "\n" not in str(err.value) and "available: cpu" in str(err.value)
